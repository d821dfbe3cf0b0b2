"""The viser replay app: scene nodes, the timeline GUI, playback, and ``.viser`` export.

:class:`ReplayViewer` takes an :class:`~steer.viewer.episode.Episode` and (when the scene is known) its
:class:`~steer.viewer.geometry.SceneGeometry`, and pushes to a real :class:`viser.ViserServer`:

Scene (node names are stable; tests check them through the server):

- ``/floor``: a grid at z = 0;
- ``/static/<geom>``: the table and the robot's mount and base link;
- ``/objects/<slug>`` (a frame posed per frame) with ``/objects/<slug>/<geom>`` children;
- ``/balls/ball<i>``: pouring balls;
- ``/robot/eef`` (a frame at the end-effector pose) with ``/robot/eef/hand/<geom>`` and the fingers
  ``/robot/eef/finger<i>`` (moved along their slide axis by ``gripper_qpos``);
- ``/robot/links/<body>`` (``robot0_link1`` ... ``robot0_link7``, frames posed per frame by forward kinematics
  of the recorded ``joint_pos``) with ``/robot/links/<body>/<geom>`` children; only when the episode has joints;
- ``/trail/path`` (the whole end-effector path, colored by segment) and ``/trail/recent`` (the last steps);
- ``/hud/instruction``: a 3D label with the current instruction (so exported recordings show it too).

Without scene geometry the objects and the end-effector are drawn as coordinate frames with labels. Without
``joint_pos`` (LeRobot datasets) the arm links are not drawn: the gripper floats at the
end-effector pose over the static base.

GUI: play/pause, frame scrubber, speed, loop, trail toggle; the task, current instruction, segment and the
planner's program with the current line marked; a colored segment timeline with a cursor (relabeled datasets:
grasp / reorient / lift / place; rollouts: one segment per skill call); a uPlot chart of the per-frame series.

All per-frame poses (objects in wxyz, fingers, arm links by ``mj_kinematics``) are computed for the whole
episode when the viewer opens (:class:`FramePoses`), so a frame update only assigns precomputed rows. Every
frame update (:meth:`ReplayViewer.show`) runs inside ``server.atomic()``, so clients apply all pose changes of
a frame together, and only sends what changed (poses, the short trail, text when it changes). Meshes go out
once, when a client connects.
"""

from __future__ import annotations

import colorsys
import hashlib
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from steer.viewer.episode import Episode
from steer.viewer.errors import ExportError
from steer.viewer.geometry import GeomSpec, SceneGeometry, arm_kinematics
from steer_common.files import atomic_write_bytes, slug
from steer_common.rotations import quat_xyzw_to_wxyz

#: Timeline colors of the STEER primitive labels (others get a stable hashed hue).
LABEL_COLORS: dict[str, tuple[int, int, int]] = {
    "grasp": (228, 87, 46),
    "lift": (77, 175, 74),
    "reorient": (55, 126, 184),
    "place": (152, 78, 163),
    "release": (255, 160, 0),
    "pour": (0, 170, 170),
    "move": (166, 86, 40),
}
SPEEDS: tuple[str, ...] = ("0.25x", "0.5x", "1x", "2x", "4x")
#: Camera looking at the table from the front-right, above (world coordinates, z up).
CAMERA_POSITION = (0.55, -0.8, 1.4)
CAMERA_LOOK_AT = (-0.12, 0.0, 0.85)
TRAIL_STEPS = 60


def label_color(label: str) -> tuple[int, int, int]:
    """The timeline color of segment label ``label`` (0-255 RGB)."""
    if label in LABEL_COLORS:
        return LABEL_COLORS[label]
    hue = int(hashlib.md5(label.encode()).hexdigest()[:4], 16) / 0xFFFF
    r, g, b = colorsys.hsv_to_rgb(hue, 0.65, 0.85)
    return int(r * 255), int(g * 255), int(b * 255)


def capsule_mesh(radius: float, half_length: float, n: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """A z-aligned capsule as ``(vertices, faces)`` (two hemispheres joined by a cylinder)."""
    rings: list[tuple[float, float]] = []  # (z, r) from bottom pole to top pole
    k = n // 2
    for i in range(k + 1):
        a = -np.pi / 2 + (np.pi / 2) * i / k
        rings.append((-half_length + radius * np.sin(a), radius * np.cos(a)))
    for i in range(k + 1):
        a = (np.pi / 2) * i / k
        rings.append((half_length + radius * np.sin(a), radius * np.cos(a)))
    theta = np.linspace(0, 2 * np.pi, n, endpoint=False)
    verts = np.array([(r * np.cos(t), r * np.sin(t), z) for z, r in rings for t in theta], dtype=np.float32)
    faces = []
    for i in range(len(rings) - 1):
        for j in range(n):
            a, b = i * n + j, i * n + (j + 1) % n
            c, d = a + n, b + n
            faces += [(a, b, d), (a, d, c)]
    return verts, np.array(faces, dtype=np.int32)


@dataclass
class ExportStats:
    """What :meth:`ReplayViewer.export` wrote.

    Attributes:
        path: the ``.viser`` file.
        bytes: its size on disk (zstd-compressed).
        frames: frames recorded into it.
        duration_s: playback length in seconds.
        seconds: time the export took.
    """

    path: Path
    bytes: int
    frames: int
    duration_s: float
    seconds: float


@dataclass
class FramePoses:
    """Every frame's poses in viser's conventions, computed once when the viewer opens (vectorized).

    Attributes:
        object_pos: ``(T, N, 3)`` object positions, or ``None``.
        object_wxyz: ``(T, N, 4)`` object orientations (wxyz), or ``None``.
        eef_wxyz: ``(T, 4)`` end-effector orientation (wxyz), or ``None``.
        finger_pos: ``(T, 2, 3)`` finger offsets along their slide axes in the end-effector frame, or ``None``.
        link_names: arm link bodies posed per frame (empty when the episode has no ``joint_pos``).
        link_pos: ``(T, L, 3)`` link body positions, or ``None``.
        link_wxyz: ``(T, L, 4)`` link body orientations (wxyz), or ``None``.
        seconds: time the precomputation took.
    """

    object_pos: np.ndarray | None = None
    object_wxyz: np.ndarray | None = None
    eef_wxyz: np.ndarray | None = None
    finger_pos: np.ndarray | None = None
    link_names: list[str] = field(default_factory=list)
    link_pos: np.ndarray | None = None
    link_wxyz: np.ndarray | None = None
    seconds: float = 0.0


def frame_poses(episode: Episode, geometry: SceneGeometry | None) -> FramePoses:
    """Precompute :class:`FramePoses` of ``episode`` (arm links when it has joints and ``geometry`` an arm)."""
    t0 = time.perf_counter()
    ep, geo = episode, geometry
    out = FramePoses()
    if ep.object_poses is not None:
        out.object_pos = np.ascontiguousarray(ep.object_poses[..., :3], dtype=np.float64)
        out.object_wxyz = quat_xyzw_to_wxyz(ep.object_poses[..., 3:7]).astype(np.float64)
    if ep.eef_quat is not None:
        out.eef_wxyz = quat_xyzw_to_wxyz(ep.eef_quat).astype(np.float64)
    if geo is not None and ep.gripper_qpos is not None:
        dq = ep.gripper_qpos.astype(np.float64) - geo.finger_q0[None, :]  # (T, 2)
        out.finger_pos = dq[:, :, None] * geo.finger_axes[None, :, :]
    if geo is not None and geo.arm is not None and ep.joint_pos is not None and geo.owned("link"):
        poses = arm_kinematics(geo.arm, ep.joint_pos)
        out.link_names = list(geo.arm.links)
        out.link_pos, out.link_wxyz = poses.link_pos, poses.link_wxyz
    out.seconds = time.perf_counter() - t0
    return out


@dataclass
class _State:
    frame: int = -1
    instruction: str | None = None
    line: int | None = None
    segment: Any = None
    cursor: int = -1
    playing: bool = False
    extra: dict[str, Any] = field(default_factory=dict)


class ReplayViewer:
    """Replays one episode in a viser server (see the module docstring for the scene and GUI layout).

    Example::

        import viser
        from steer.viewer import load_episode, scene_geometry
        ep = load_episode("out/pick")
        viewer = ReplayViewer(viser.ViserServer(port=8080), ep, scene_geometry(ep.scene))
        viewer.show(100)          # jump to frame 100 (what the scrubber does)
        viewer.export("pick.viser")

    Args:
        server: a running viser server.
        episode: what to replay.
        geometry: the scene's geoms, or ``None`` to draw frames and the trail only.
        gui: build the GUI panel (``False`` for export-only runs).
        lite: light rendering for software-WebGL clients (headless Chromium, VMs without a GPU): no shadows and
            no environment map (whose prefiltering takes software WebGL tens of seconds), lit by an ambient and a
            hemisphere light instead. Exported recordings inherit the choice.
    """

    def __init__(
        self,
        server: Any,
        episode: Episode,
        geometry: SceneGeometry | None = None,
        *,
        gui: bool = True,
        lite: bool = False,
    ):
        self.server = server
        self.episode = episode
        self.geometry = geometry
        self.node_names: list[str] = []
        self._lock = threading.RLock()
        self._state = _State()
        self._object_frames: dict[str, Any] = {}
        self._ball_nodes: list[Any] = []
        self._eef: Any = None
        self._fingers: list[Any] = []
        self._links: list[Any] = []
        self._trail: Any = None
        self._path: Any = None
        self._label: Any = None
        self._gui: dict[str, Any] = {}
        self._stop = threading.Event()
        self._player: threading.Thread | None = None
        self._speed = 1.0
        self._loop = True
        self._show_gui = gui
        self._lite = bool(lite)
        self.poses = frame_poses(episode, geometry)
        with server.atomic():
            self._build_scene()
        if gui:
            self._build_gui()
        self.show(0)

    # ------------------------------------------------------------------------------------------------
    # Scene

    def _add(self, name: str) -> str:
        self.node_names.append(name)
        return name

    def _add_geom(self, parent: str, g: GeomSpec) -> None:
        scene = self.server.scene
        name = self._add(f"{parent}/{g.name}")
        rgba = np.clip(np.asarray(g.rgba), 0.0, 1.0)
        color = tuple(int(round(c * 255)) for c in rgba[:3])
        opacity = float(rgba[3]) if rgba[3] < 0.999 else None
        kw = {
            "wxyz": np.asarray(g.wxyz),
            "position": np.asarray(g.pos),
            "cast_shadow": not self._lite,
            "receive_shadow": not self._lite,
        }
        size = g.size
        if g.kind == "box":
            scene.add_box(name, color=color, dimensions=tuple(2 * s for s in size), opacity=opacity, **kw)
        elif g.kind == "cylinder":
            scene.add_cylinder(
                name,
                radius=size[0],
                height=2 * size[1],
                color=color,
                opacity=opacity,
                radial_segments=24,
                **kw,
            )
        elif g.kind == "sphere":
            scene.add_icosphere(name, radius=size[0], color=color, opacity=opacity, subdivisions=2, **kw)
        elif g.kind == "ellipsoid":
            scene.add_icosphere(name, radius=1.0, scale=tuple(size), color=color, opacity=opacity, **kw)
        elif g.kind == "capsule":
            v, f = capsule_mesh(size[0], size[1])
            scene.add_mesh_simple(name, v, f, color=color, opacity=opacity, **kw)
        elif g.kind == "mesh" and self.geometry is not None:
            v, f = self.geometry.meshes[g.mesh]
            scene.add_mesh_simple(name, v, f, color=color, opacity=opacity, **kw)

    def _build_scene(self) -> None:
        scene = self.server.scene
        ep, geo = self.episode, self.geometry
        scene.set_up_direction("+z")
        if self._lite:
            scene.configure_default_lights(enabled=True, cast_shadow=False)
            scene.configure_environment_map(hdri=None)
            scene.add_light_ambient(self._add("/lights/ambient"), intensity=0.8)
            scene.add_light_hemisphere(
                self._add("/lights/hemisphere"),
                sky_color=(255, 255, 255),
                ground_color=(120, 110, 100),
                intensity=1.2,
            )
        self.server.initial_camera.position = CAMERA_POSITION
        self.server.initial_camera.look_at = CAMERA_LOOK_AT
        scene.add_grid(self._add("/floor"), width=4.0, height=4.0, cell_size=0.1, section_size=0.5)
        if geo is not None:
            scene.add_frame(self._add("/static"), show_axes=False)
            for g in geo.owned("static"):
                self._add_geom("/static", g)
        scene.add_frame(self._add("/objects"), show_axes=False)
        for name in ep.object_names:
            node = self._add(f"/objects/{slug(name)}")
            geoms = geo.owned("object", name) if geo is not None else []
            self._object_frames[name] = scene.add_frame(
                node, show_axes=not geoms, axes_length=0.06, axes_radius=0.004
            )
            for g in geoms:
                self._add_geom(node, g)
            if not geoms:
                scene.add_label(self._add(f"{node}/label"), name, position=(0.0, 0.0, 0.05))
        if ep.balls is not None and ep.balls.shape[1]:
            scene.add_frame(self._add("/balls"), show_axes=False)
            ball_geoms = geo.owned("ball") if geo is not None else []
            radius = ball_geoms[0].size[0] if ball_geoms else 0.011
            for i in range(ep.balls.shape[1]):
                self._ball_nodes.append(
                    scene.add_icosphere(
                        self._add(f"/balls/ball{i}"), radius=radius, color=(242, 204, 26), subdivisions=2
                    )
                )
        scene.add_frame(self._add("/robot"), show_axes=False)
        poses = self.poses
        if geo is not None and poses.link_pos is not None:
            scene.add_frame(self._add("/robot/links"), show_axes=False)
            for i, body in enumerate(poses.link_names):
                node = self._add(f"/robot/links/{body}")
                self._links.append(
                    scene.add_frame(
                        node, show_axes=False, position=poses.link_pos[0, i], wxyz=poses.link_wxyz[0, i]
                    )
                )
                for g in geo.owned("link", body):
                    self._add_geom(node, g)
        self._eef = scene.add_frame(
            self._add("/robot/eef"), show_axes=True, axes_length=0.05, axes_radius=0.003
        )
        if geo is not None and geo.owned("gripper"):
            scene.add_frame(self._add("/robot/eef/hand"), show_axes=False)
            for g in geo.owned("gripper"):
                self._add_geom("/robot/eef/hand", g)
            for i in range(2):
                node = self._add(f"/robot/eef/finger{i}")
                self._fingers.append(scene.add_frame(node, show_axes=False))
                for g in geo.owned("finger", str(i)):
                    self._add_geom(node, g)
        # Trails: the whole path colored by segment (static) and the recent steps (updated per frame).
        pts = ep.eef_pos.astype(np.float32)
        if len(pts) >= 2:
            seg_colors = np.tile(np.array([[150, 150, 150]], dtype=np.uint8), (len(pts) - 1, 1))
            for s in ep.segments:
                seg_colors[max(0, s.start) : max(0, min(s.end, len(pts) - 1))] = label_color(s.label)
            path = np.stack([pts[:-1], pts[1:]], axis=1)
            colors = np.repeat(seg_colors[:, None, :], 2, axis=1)
            scene.add_frame(self._add("/trail"), show_axes=False)
            self._path = scene.add_line_segments(
                self._add("/trail/path"), path, colors, thickness=2.0, thickness_units="screen"
            )
            self._trail = scene.add_line_segments(
                self._add("/trail/recent"),
                self._recent_trail(0),
                (255, 40, 40),
                thickness=5.0,
                thickness_units="screen",
            )
        scene.add_frame(self._add("/hud"), show_axes=False)
        self._label = scene.add_label(
            self._add("/hud/instruction"),
            self._instruction(0) or " ",
            position=(-0.05, 0.0, 1.2),
            anchor="bottom-center",
            font_screen_scale=1.2,
        )

    def _recent_trail(self, frame: int) -> np.ndarray:
        lo = max(0, frame - TRAIL_STEPS + 1)
        pts = self.episode.eef_pos[lo : frame + 1].astype(np.float32)
        if len(pts) < TRAIL_STEPS:  # pad with the first point: fixed-size, degenerate segments
            pts = np.concatenate([np.repeat(pts[:1], TRAIL_STEPS - len(pts), axis=0), pts])
        return np.stack([pts[:-1], pts[1:]], axis=1)

    def _instruction(self, frame: int) -> str:
        ep = self.episode
        if ep.instruction.size:
            text = str(ep.instruction[frame])
            if text:
                return text
        seg = ep.segment_at(frame)
        return seg.text if seg else (ep.task or "")

    # ------------------------------------------------------------------------------------------------
    # GUI

    def _build_gui(self) -> None:
        gui, ep = self.server.gui, self.episode
        t = ep.n_frames
        title = ep.task or ep.path.name
        info = [
            f"**{title}**",
            "",
            f"{ep.source} `{ep.path.name}`, episode {ep.episode_index}, {t} frames @ {ep.fps:g} Hz",
        ]
        if ep.scene:
            info.append(f"scene `{ep.scene}`" + (f", seed {ep.seed}" if ep.seed is not None else ""))
        if "success" in ep.meta:
            info.append("result: " + ("**SUCCESS**" if ep.meta["success"] else "**FAILURE**"))
        if self.geometry is None:
            info.append("_scene unknown: drawing frames and the end-effector trail_")
        self._gui["info"] = gui.add_markdown("\n\n".join(info))
        with gui.add_folder("Playback"):
            play = gui.add_button("Play", icon=None)
            frame = gui.add_slider("Frame", min=0, max=max(t - 1, 0), step=1, initial_value=0)
            speed = gui.add_dropdown("Speed", SPEEDS, initial_value="1x")
            loop = gui.add_checkbox("Loop", initial_value=True)
            trail = gui.add_checkbox("Trail", initial_value=True)
        self._gui.update(play=play, frame=frame, speed=speed, loop=loop, trail=trail)
        self._gui["now"] = gui.add_markdown("")
        if ep.segments:
            self._gui["timeline"] = gui.add_html(self._timeline_html(0))
        if ep.program:
            self._gui["program"] = gui.add_markdown(self._program_md(None))
        if ep.series and t >= 2:
            import viser.uplot as uplot

            x = np.arange(t, dtype=np.float64) / ep.fps
            names = list(ep.series)
            palette = [(228, 87, 46), (55, 126, 184), (77, 175, 74), (152, 78, 163)]
            series = [uplot.Series(label="time (s)")] + [
                uplot.Series(label=n, stroke="rgb({},{},{})".format(*palette[i % len(palette)]), width=1.5)
                for i, n in enumerate(names)
            ]
            self._gui["chart"] = gui.add_uplot(
                (x, *(ep.series[n].astype(np.float64) for n in names)),
                tuple(series),
                title="signals (x: seconds)",
                scales={"x": uplot.Scale(time=False)},
                aspect=2.0,
            )

        @play.on_click
        def _(_event: Any) -> None:
            self.pause() if self._state.playing else self.play()

        @frame.on_update
        def _(_event: Any) -> None:
            self.show(int(frame.value))

        @speed.on_update
        def _(_event: Any) -> None:
            self._speed = float(speed.value.rstrip("x"))

        @loop.on_update
        def _(_event: Any) -> None:
            self._loop = bool(loop.value)

        @trail.on_update
        def _(_event: Any) -> None:
            for node in (self._trail, self._path):
                if node is not None:
                    node.visible = bool(trail.value)

    def _timeline_html(self, frame: int) -> str:
        ep = self.episode
        t = max(ep.n_frames, 1)
        parts = [
            '<div style="position:relative;height:22px;margin:4px 0;background:#eee;border-radius:3px;'
            'overflow:hidden;font:10px sans-serif">'
        ]
        for s in ep.segments:
            r, g, b = label_color(s.label)
            left, width = 100.0 * s.start / t, 100.0 * (s.end - s.start) / t
            parts.append(
                f'<div title="{_esc(s.text)}" style="position:absolute;left:{left:.2f}%;width:{width:.2f}%;'
                f"top:0;bottom:0;background:rgb({r},{g},{b});color:#fff;overflow:hidden;white-space:nowrap;"
                f'padding-left:2px">{_esc(s.label)}</div>'
            )
        parts.append(
            f'<div style="position:absolute;left:{100.0 * frame / t:.2f}%;top:0;bottom:0;width:2px;'
            'background:#000"></div></div>'
        )
        labels = list(dict.fromkeys(s.label for s in ep.segments))
        legend = " ".join(
            '<span style="display:inline-block;width:9px;height:9px;background:rgb({},{},{})"></span> {}'.format(
                *label_color(lab), _esc(lab)
            )
            for lab in labels
        )
        parts.append(f'<div style="font:11px sans-serif">{legend}</div>')
        return "".join(parts)

    def _program_md(self, line: int | None) -> str:
        src = (self.episode.program or "").rstrip().splitlines()
        rows = [("▶ " if line == i else "  ") + f"{i:>2} {text}" for i, text in enumerate(src, 1)]
        return "**program**\n```\n" + "\n".join(rows) + "\n```"

    # ------------------------------------------------------------------------------------------------
    # Frames

    def show(self, frame: int) -> None:
        """Pose everything at ``frame`` (clamped to the episode) in one atomic update; updates the GUI text."""
        ep = self.episode
        frame = int(np.clip(frame, 0, max(ep.n_frames - 1, 0)))
        with self._lock:
            st = self._state
            if frame == st.frame:
                return
            poses = self.poses
            with self.server.atomic():
                if poses.object_pos is not None and poses.object_wxyz is not None:
                    for i, name in enumerate(ep.object_names):
                        node = self._object_frames[name]
                        node.position = poses.object_pos[frame, i]
                        node.wxyz = poses.object_wxyz[frame, i]
                for i, node in enumerate(self._ball_nodes):
                    node.position = ep.balls[frame, i]
                self._eef.position = ep.eef_pos[frame]
                if poses.eef_wxyz is not None:
                    self._eef.wxyz = poses.eef_wxyz[frame]
                if self._fingers and poses.finger_pos is not None:
                    for i, node in enumerate(self._fingers):
                        node.position = poses.finger_pos[frame, i]
                if self._links and poses.link_pos is not None and poses.link_wxyz is not None:
                    for i, node in enumerate(self._links):
                        node.position = poses.link_pos[frame, i]
                        node.wxyz = poses.link_wxyz[frame, i]
                if self._trail is not None:
                    self._trail.points = self._recent_trail(frame)
                text = self._instruction(frame)
                if text != st.instruction and self._label is not None:
                    self._label.text = text or " "
            st.frame = frame
            if self._show_gui:
                self._update_gui(frame, text)
            st.instruction = text

    def _update_gui(self, frame: int, text: str) -> None:
        ep, st, g = self.episode, self._state, self._gui
        if int(g["frame"].value) != frame:
            g["frame"].value = frame  # re-enters show(), which returns at once (same frame)
        seg = ep.segment_at(frame)
        if text != st.instruction or seg != st.segment:
            lines = [f"**now:** {_esc(text) or '—'}"]
            if seg is not None:
                lines.append(f"segment: `{seg.label}` (frames {seg.start}-{seg.end - 1})")
            g["now"].content = "\n\n".join(lines)
            st.segment = seg
        if "timeline" in g:
            cursor = int(1000 * frame / max(ep.n_frames, 1))  # 0.1 % steps: at most 1000 updates
            if cursor != st.cursor:
                g["timeline"].content = self._timeline_html(frame)
                st.cursor = cursor
        if "program" in g:
            line = int(ep.program_line[frame]) if ep.program_line.size else -1
            line = line if line > 0 else None
            if line != st.line:
                g["program"].content = self._program_md(line)
                st.line = line

    # ------------------------------------------------------------------------------------------------
    # Playback

    @property
    def frame(self) -> int:
        """The frame shown now."""
        return self._state.frame

    @property
    def playing(self) -> bool:
        return self._state.playing

    def play(self) -> None:
        """Start playing from the current frame (at the chosen speed) in a background thread."""
        with self._lock:
            if self._state.playing:
                return
            self._state.playing = True
            if "play" in self._gui:
                self._gui["play"].label = "Pause"
            self._stop.clear()
            self._player = threading.Thread(target=self._run, name="steer-viewer-player", daemon=True)
            self._player.start()

    def pause(self) -> None:
        """Stop playing (the current frame stays)."""
        with self._lock:
            self._state.playing = False
            self._stop.set()
            if "play" in self._gui:
                self._gui["play"].label = "Play"

    def _run(self) -> None:
        ep = self.episode
        last = time.perf_counter()
        pos = float(max(self._state.frame, 0))
        while not self._stop.wait(1.0 / 60.0):
            now = time.perf_counter()
            pos += (now - last) * ep.fps * self._speed
            last = now
            if pos >= ep.n_frames:
                if not self._loop:
                    self.show(ep.n_frames - 1)
                    self.pause()
                    return
                pos = 0.0
            self.show(int(pos))

    def close(self) -> None:
        """Stop playback (the server is the caller's to stop)."""
        self.pause()
        if self._player is not None:
            self._player.join(timeout=1.0)

    # ------------------------------------------------------------------------------------------------
    # Export

    def export(self, path: str | Path, fps: float | None = None) -> ExportStats:
        """Write a self-contained ``.viser`` recording of the whole episode (scene + per-frame poses).

        The client plays it without a live server: serve the file and open
        ``<viser client>/?playbackPath=<url of the file>`` (it has a scrubber, pause and speed).

        Args:
            path: output file; must end in ``.viser``.
            fps: frames per second to record (default: the episode's; lower thins the frames out).

        Raises:
            ExportError: wrong suffix or the file cannot be written.
        """
        path = Path(path)
        if path.suffix != ".viser":
            raise ExportError(f"export path {path} must end in .viser (the viser client's recording format)")
        ep = self.episode
        fps = float(fps or ep.fps)
        stride = max(1, int(round(ep.fps / fps)))
        t0 = time.perf_counter()
        was_playing = self.playing
        self.pause()
        with self._lock:
            self._state.frame = -1
            self.show(0)
            serializer = self.server.get_scene_serializer()
            frames = list(range(0, ep.n_frames, stride))
            dt = stride / ep.fps
            for f in frames[1:]:
                serializer.insert_sleep(dt)
                self.show(f)
            serializer.insert_sleep(dt)
            data = serializer.serialize()
        try:
            atomic_write_bytes(path, data)
        except OSError as exc:
            raise ExportError(f"cannot write {path}: {exc}") from exc
        if was_playing:
            self.play()
        return ExportStats(
            path=path,
            bytes=len(data),
            frames=len(frames),
            duration_s=len(frames) * dt,
            seconds=time.perf_counter() - t0,
        )


def _esc(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def read_viser_file(path: str | Path) -> dict[str, Any]:
    """Decode a ``.viser`` recording (zstd + msgpack) into its header dict.

    Returns ``{"durationSeconds", "messages": [(time, message dict)...], "viserVersion", ...}``; messages
    that create scene nodes carry ``"name"``. Used by the tests and the bench to check what an export holds.
    """
    import msgspec
    import zstandard

    raw = Path(path).read_bytes()
    inner_size = int.from_bytes(raw[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[8:], max_output_size=inner_size)
    n = int.from_bytes(inner[:8], "little")
    return msgspec.msgpack.decode(inner[8 : 8 + n])


def scene_node_names(recording: dict[str, Any]) -> set[str]:
    """Names of the scene nodes a decoded ``.viser`` recording creates."""
    names: set[str] = set()
    for _t, msg in recording.get("messages", []):
        if isinstance(msg, dict) and isinstance(msg.get("name"), str):
            names.add(msg["name"])
    return names
