"""Scene geometry for the viewer: every visual geom of a tabletop scene's MuJoCo model, grouped by what moves it.

:func:`scene_geometry` builds the robosuite scene (:class:`sim_scenes.tabletop.TabletopEnv`) once, reads the
MuJoCo model's visual geoms (group 1: boxes, cylinders, spheres, capsules, ellipsoids, meshes with their
vertices and faces) and expresses each in the frame of its *owner*:

- ``static``: the table and the robot's mount and base link (``robot0_link0``), in world coordinates;
- ``object``: a named object's geoms relative to its root body (the pose recordings store per frame);
- ``ball``: a pouring ball relative to its centre;
- ``gripper``: the Panda hand relative to the end-effector frame (``eef_pos`` = grip site, ``eef_quat`` =
  hand body orientation, as ``robot0_eef_pos``/``robot0_eef_quat`` are observed);
- ``finger``: each finger relative to the end-effector frame at the finger joint position ``finger_q0``, and
  the slide axis (``finger_axes``) it moves along with ``gripper_qpos``;
- ``link``: the arm links ``robot0_link1`` ... ``robot0_link7``, each relative to its own body frame.

The arm's kinematic chain (:class:`ArmChain`) is kept as a tiny MJCF (bodies, hinge joints and a grip body, no
geoms): :func:`arm_kinematics` compiles it with plain MuJoCo (milliseconds, no robosuite) and runs
``mj_kinematics`` per frame on recorded ``joint_pos``, ahead of playback, to pose the links. Planes (the floor)
and the arena walls are left out (the viewer draws a grid).

Building robosuite costs seconds (importing it ~1.5 s plus ``TabletopEnv`` ~1.9 s on an idle 2-core machine,
more under load), so the result is cached as an ``.npz`` under ``$STEER_CACHE_DIR/viewer`` (default
``~/.cache/steer/viewer``), keyed by the scene name, the installed robosuite/mujoco versions and the source of
the scene modules and of this module: a changed scene (or extractor) rebuilds. A warm cache never imports
robosuite. Recording a rollout (``skills_api``) also writes the geometry into the rollout directory
(:func:`save_rollout_geometry`, ~2 MB compressed), which the viewer reads first: a rollout opens without
robosuite on any machine, cache or not, and shows the scene it was recorded in.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from steer.viewer.errors import SceneGeometryError
from steer_common.files import atomic_write

#: File a recorded rollout carries its scene's geometry in (next to ``manifest.json``), so that viewing it
#: anywhere needs neither robosuite nor a warm cache, and shows the scene as it was recorded.
ROLLOUT_GEOMETRY_FILE = "scene_geometry.npz"
#: What reading a stale, truncated or foreign ``.npz`` raises (callers then rebuild or fall back).
_UNREADABLE = (SceneGeometryError, OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile)
#: Bumped when the extracted layout changes (invalidates caches).
GEOMETRY_VERSION = 2
#: MuJoCo geom types (``mjtGeom``) the viewer draws.
GEOM_KINDS = {2: "sphere", 3: "capsule", 4: "ellipsoid", 5: "cylinder", 6: "box", 7: "mesh"}
#: Colour drawn for white-tinted textured materials (the table's wood), which viser cannot texture.
TEXTURED_COLOR = (0.72, 0.6, 0.46)
STATIC_BODY_PREFIXES = ("table", "fixed_mount0_", "robot0_base", "robot0_link0")
#: The Panda's moving links (drawn when a recording holds ``joint_pos``) and its arm joints, in qpos order.
ARM_LINKS = tuple(f"robot0_link{i}" for i in range(1, 8))
ARM_JOINTS = tuple(f"robot0_joint{i}" for i in range(1, 8))


@dataclass
class GeomSpec:
    """One visual geom, posed in its owner's frame.

    Attributes:
        name: scene-node-safe name, unique within its owner.
        owner: ``static``, ``object``, ``ball``, ``gripper``, ``finger`` or ``link``.
        key: the object name, ball index, finger index or link body name (``""`` for static and gripper).
        kind: ``box``, ``cylinder``, ``sphere``, ``capsule``, ``ellipsoid`` or ``mesh``.
        size: MuJoCo ``geom_size`` (half extents / radius, half length ...).
        rgba: colour in 0..1 (the material's colour when the geom has one).
        pos: position in the owner frame.
        wxyz: orientation in the owner frame (viser's quaternion order).
        mesh: index into :attr:`SceneGeometry.meshes` for ``mesh`` geoms, else -1.
    """

    name: str
    owner: str
    key: str
    kind: str
    size: list[float]
    rgba: list[float]
    pos: list[float]
    wxyz: list[float]
    mesh: int = -1


@dataclass
class ArmChain:
    """The arm's kinematic chain as a standalone MJCF, enough to pose the links from the 7 joint angles.

    Attributes:
        joints: arm joint names in the order of the recorded ``joint_pos`` (= the chain model's qpos).
        links: link body names, in the order :func:`arm_kinematics` returns their poses.
        xml: MJCF with ``robot0_link0`` at its world pose and the nested links, their hinge joints and a fixed
            body ``grip`` at the grip site with the hand body's orientation (= the recorded ``eef_pos``/``eef_quat``).
    """

    joints: list[str]
    links: list[str]
    xml: str


@dataclass
class SceneGeometry:
    """All visual geoms of a scene plus the mesh data and the finger kinematics.

    Attributes:
        scene: scene preset name.
        geoms: every drawn geom.
        meshes: ``{index: (vertices (V, 3) float32, faces (F, 3) int32)}`` in the geom frame.
        object_names: the scene's objects (the owners of ``object`` geoms).
        n_balls: pouring balls in the scene.
        finger_axes: ``(2, 3)`` slide axis of each finger in the end-effector frame.
        finger_q0: ``(2,)`` finger joint positions the ``finger`` geoms are posed at.
        arm: the arm's kinematic chain, or ``None`` (a scene whose robot is not the Panda layout).
        source: where it came from: ``built`` (extracted from a robosuite build just now), ``cache`` (the
            on-disk cache), ``rollout`` (the copy a recording carries, :data:`ROLLOUT_GEOMETRY_FILE`) or
            ``dataset`` (the copy ``steer collect`` stores in a dataset's ``meta/``).
    """

    scene: str
    geoms: list[GeomSpec]
    meshes: dict[int, tuple[np.ndarray, np.ndarray]]
    object_names: list[str]
    n_balls: int
    finger_axes: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    finger_q0: np.ndarray = field(default_factory=lambda: np.zeros(2))
    arm: ArmChain | None = None
    source: str = "built"

    @property
    def from_cache(self) -> bool:
        """Whether this was read from disk (cache, rollout or dataset copy) rather than extracted just now."""
        return self.source != "built"

    def owned(self, owner: str, key: str | None = None) -> list[GeomSpec]:
        """Geoms of ``owner`` (and ``key`` when given)."""
        return [g for g in self.geoms if g.owner == owner and (key is None or g.key == key)]

    @property
    def n_triangles(self) -> int:
        """Triangles over all drawn meshes (each mesh counted once per geom using it)."""
        return int(sum(self.meshes[g.mesh][1].shape[0] for g in self.geoms if g.mesh >= 0))

    # ---- cache -------------------------------------------------------------------------------------------
    def save(self, path: Path, compress: bool = False) -> None:
        """Write this geometry as one ``.npz`` (atomically: a temp file, then renamed).

        ``compress`` (zlib) makes the file ~3x smaller (6.3 MB -> 2.0 MB for ``tabletop``) for ~0.2 s more
        writing and ~0.05 s more reading: used for the copy a rollout carries, not for the local cache.
        """
        header = {
            "scene": self.scene,
            "geoms": [asdict(g) for g in self.geoms],
            "object_names": self.object_names,
            "n_balls": self.n_balls,
            "arm": asdict(self.arm) if self.arm is not None else None,
            "version": GEOMETRY_VERSION,
        }
        arrays: dict[str, np.ndarray] = {
            "header": np.array(json.dumps(header)),
            "finger_axes": np.asarray(self.finger_axes, dtype=np.float64),
            "finger_q0": np.asarray(self.finger_q0, dtype=np.float64),
        }
        for i, (v, f) in self.meshes.items():
            arrays[f"mesh{i}_v"] = v
            arrays[f"mesh{i}_f"] = f
        savez = np.savez_compressed if compress else np.savez
        atomic_write(path, lambda tmp: savez(tmp, **arrays), suffix=".npz")  # np.savez adds .npz without it

    @classmethod
    def load(cls, path: Path, source: str = "cache") -> SceneGeometry:
        """Read a geometry written by :meth:`save` (``source``: recorded in :attr:`source`)."""
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["header"]))
            if header.get("version") != GEOMETRY_VERSION:
                raise SceneGeometryError(f"{path} is geometry version {header.get('version')}")
            geoms = [GeomSpec(**g) for g in header["geoms"]]
            meshes = {
                g.mesh: (data[f"mesh{g.mesh}_v"], data[f"mesh{g.mesh}_f"]) for g in geoms if g.mesh >= 0
            }
            return cls(
                scene=header["scene"],
                geoms=geoms,
                meshes=meshes,
                object_names=list(header["object_names"]),
                n_balls=int(header["n_balls"]),
                finger_axes=data["finger_axes"],
                finger_q0=data["finger_q0"],
                arm=ArmChain(**header["arm"]) if header.get("arm") else None,
                source=source,
            )


# ---------------------------------------------------------------------------------------------------------
# Extraction from the MuJoCo model


def _mat_to_wxyz(m: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(m, dtype=np.float64).reshape(9))
    return q


#: What moves a body: ``(owner, key, reference position, reference rotation)``, the frame its geoms are in.
_Owner = tuple[str, str, np.ndarray, np.ndarray]


def _subtree(model: Any, root: int) -> set[int]:
    """Body ``root`` and every body below it."""
    out = {root}
    for b in range(model.nbody):
        p = b
        while p > 0:
            if p in out:
                out.add(b)
                break
            p = int(model.body_parentid[p])
    return out


def _body_frame(data: Any, b: int) -> tuple[np.ndarray, np.ndarray]:
    return data.xpos[b].copy(), data.xmat[b].reshape(3, 3).copy()


def _body_owners(
    model: Any, data: Any, rs: Any
) -> tuple[dict[int, _Owner], np.ndarray, np.ndarray, ArmChain | None]:
    """Who moves each body of the robosuite env ``rs`` (objects, balls, gripper, fingers, links, static).

    Returns ``(owner per body id, finger_axes, finger_q0, arm chain)``; bodies of no owner are not drawn.
    """
    import mujoco

    owner_of_body: dict[int, _Owner] = {}
    for name, obj in rs.scene_objects.items():
        root = model.body(obj.root_body).id
        for b in _subtree(model, root):
            owner_of_body[b] = ("object", name, *_body_frame(data, root))
    for i, ball in enumerate(rs.balls):
        root = model.body(ball.root_body).id
        for b in _subtree(model, root):
            owner_of_body[b] = ("ball", str(i), *_body_frame(data, root))
    gripper = rs.robots[0].gripper["right"]
    hand = model.body(rs.robots[0].robot_model.eef_name["right"]).id
    site = model.site(f"{gripper.naming_prefix}grip_site").id
    eef_ref = (data.site_xpos[site].copy(), data.xmat[hand].reshape(3, 3).copy())
    finger_joints = [f"{gripper.naming_prefix}finger_joint1", f"{gripper.naming_prefix}finger_joint2"]
    finger_axes = np.zeros((2, 3))
    finger_q0 = np.zeros(2)
    finger_roots: dict[int, int] = {}
    for i, jn in enumerate(finger_joints):
        j = model.joint(jn).id
        fb = int(model.jnt_bodyid[j])
        finger_roots[fb] = i
        world_axis = data.xmat[fb].reshape(3, 3) @ model.jnt_axis[j]
        finger_axes[i] = eef_ref[1].T @ world_axis
        finger_q0[i] = data.qpos[model.jnt_qposadr[j]]
    for b in _subtree(model, model.body(gripper.root_body).id):
        owner_of_body.setdefault(b, ("gripper", "", *eef_ref))
    for fb, i in finger_roots.items():
        for b in _subtree(model, fb):
            owner_of_body[b] = ("finger", str(i), *eef_ref)
    arm = _arm_chain(model, data, site, hand)
    if arm is not None:
        for name in arm.links:
            b = model.body(name).id
            owner_of_body.setdefault(b, ("link", name, *_body_frame(data, b)))
    for b in range(model.nbody):
        body_name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
        if b not in owner_of_body and body_name.startswith(STATIC_BODY_PREFIXES):
            owner_of_body[b] = ("static", "", np.zeros(3), np.eye(3))
    return owner_of_body, finger_axes, finger_q0, arm


def _visual_geoms(
    model: Any, data: Any, owner_of_body: dict[int, _Owner]
) -> tuple[list[GeomSpec], dict[int, tuple[np.ndarray, np.ndarray]]]:
    """The drawn geoms (visual group 1, visible, of an owned body) in their owners' frames, and the meshes."""
    import mujoco

    geoms: list[GeomSpec] = []
    meshes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    counts: dict[tuple[str, str], int] = {}
    for g in range(model.ngeom):
        kind = GEOM_KINDS.get(int(model.geom_type[g]))
        owner = owner_of_body.get(int(model.geom_bodyid[g]))
        if kind is None or owner is None or int(model.geom_group[g]) != 1:
            continue
        rgba = model.geom_rgba[g].copy()
        mat = int(model.geom_matid[g])
        if mat >= 0:
            rgba = model.mat_rgba[mat].copy()
            if np.any(np.asarray(model.mat_texid[mat]) >= 0) and np.allclose(rgba[:3], 1.0):
                rgba[:3] = TEXTURED_COLOR  # a textured (white-tinted) material: use its typical tone
        if rgba[3] <= 0.0:
            continue
        what, key, ref_p, ref_r = owner
        pos = ref_r.T @ (data.geom_xpos[g] - ref_p)
        rot = ref_r.T @ data.geom_xmat[g].reshape(3, 3)
        mesh = -1
        if kind == "mesh":
            mesh = int(model.geom_dataid[g])
            if mesh not in meshes:
                va, vn = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
                fa, fn = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
                meshes[mesh] = (
                    model.mesh_vert[va : va + vn].astype(np.float32),
                    model.mesh_face[fa : fa + fn].astype(np.int32),
                )
        n = counts.get((what, key), 0)
        counts[(what, key)] = n + 1
        gname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        safe = "".join(c if c.isalnum() or c in "_-" else "_" for c in gname) or kind
        geoms.append(
            GeomSpec(
                name=f"g{n}_{safe}",
                owner=what,
                key=key,
                kind=kind,
                size=[float(x) for x in model.geom_size[g]],
                rgba=[float(x) for x in rgba],
                pos=[float(x) for x in pos],
                wxyz=[float(x) for x in _mat_to_wxyz(rot)],
                mesh=mesh,
            )
        )
    return geoms, meshes


def extract_geometry(scene: str, env: Any = None) -> SceneGeometry:
    """Read the visual geoms of scene ``scene`` (slow when it builds robosuite: seconds).

    Args:
        scene: scene preset name (``tabletop``, ``tabletop_novel``).
        env: an already built :class:`sim_scenes.tabletop.TabletopEnv` of that scene to read instead of
            building one (it is left open).

    Raises:
        SceneGeometryError: unknown scene, or robosuite/MuJoCo failed to build it.
    """
    import mujoco

    from sim_scenes import SceneError
    from sim_scenes.tabletop import TabletopEnv, scene_config

    owned = env is None
    if env is None:
        try:
            env = TabletopEnv(scene_config(scene, cameras=()))
        except SceneError as exc:
            raise SceneGeometryError(str(exc)) from exc
        except Exception as exc:  # robosuite/MuJoCo build failures surface as many types
            raise SceneGeometryError(f"could not build scene {scene!r}: {type(exc).__name__}: {exc}") from exc
    try:
        model = env.sim.model._model
        data = env.sim.data._data
        mujoco.mj_forward(model, data)
        owner_of_body, finger_axes, finger_q0, arm = _body_owners(model, data, env._env)
        geoms, meshes = _visual_geoms(model, data, owner_of_body)
        return SceneGeometry(
            scene=scene,
            geoms=geoms,
            meshes=meshes,
            object_names=list(env.object_names),
            n_balls=len(env._env.balls),
            finger_axes=finger_axes,
            finger_q0=finger_q0,
            arm=arm,
        )
    finally:
        if owned:
            env.close()


def _fmt(values: Any) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.asarray(values).reshape(-1))


def _arm_chain(model: Any, data: Any, grip_site: int, hand: int) -> ArmChain | None:
    """The arm's chain (link0 at its world pose, links 1-7 with their hinges, a grip body), or ``None``.

    ``None`` when the model lacks the Panda's link/joint names or they do not form one chain with one hinge
    per link (nothing else is assumed about the robot).
    """
    import mujoco

    try:
        bodies = [model.body(n).id for n in ("robot0_link0", *ARM_LINKS)]
        joints = [model.joint(n).id for n in ARM_JOINTS]
    except KeyError:
        return None
    for parent, child in zip(bodies, bodies[1:], strict=False):
        if int(model.body_parentid[child]) != parent:
            return None
    if [int(model.jnt_bodyid[j]) for j in joints] != bodies[1:] or any(
        int(model.jnt_type[j]) != mujoco.mjtJoint.mjJNT_HINGE for j in joints
    ):
        return None
    last = bodies[-1]
    r_last = data.xmat[last].reshape(3, 3)
    site_pos = r_last.T @ (data.site_xpos[grip_site] - data.xpos[last])
    site_quat = _mat_to_wxyz(r_last.T @ data.xmat[hand].reshape(3, 3))
    inertial = '<inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>'
    head = (
        f'<body name="robot0_link0" pos="{_fmt(data.xpos[bodies[0]])}" quat="{_fmt(data.xquat[bodies[0]])}">'
        + inertial
    )
    parts = [head]
    for b, j in zip(bodies[1:], joints, strict=True):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
        jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        parts.append(
            f'<body name="{name}" pos="{_fmt(model.body_pos[b])}" quat="{_fmt(model.body_quat[b])}">{inertial}'
            f'<joint name="{jname}" type="hinge" pos="{_fmt(model.jnt_pos[j])}" axis="{_fmt(model.jnt_axis[j])}"/>'
        )
    parts.append(f'<body name="grip" pos="{_fmt(site_pos)}" quat="{_fmt(site_quat)}">{inertial}</body>')
    parts.append("</body>" * len(bodies))
    xml = '<mujoco model="arm_chain"><worldbody>' + "".join(parts) + "</worldbody></mujoco>"
    return ArmChain(joints=list(ARM_JOINTS), links=list(ARM_LINKS), xml=xml)


@dataclass
class ArmPoses:
    """Per-frame poses from :func:`arm_kinematics` (world frame, viser's wxyz quaternions).

    Attributes:
        link_pos: ``(T, L, 3)`` position of each link body (order :attr:`ArmChain.links`).
        link_wxyz: ``(T, L, 4)`` orientation of each link body.
        grip_pos: ``(T, 3)`` the grip site (what a recording's ``eef_pos`` holds).
        grip_wxyz: ``(T, 4)`` the hand orientation (what ``eef_quat`` holds, reordered to wxyz).
    """

    link_pos: np.ndarray
    link_wxyz: np.ndarray
    grip_pos: np.ndarray
    grip_wxyz: np.ndarray


def arm_kinematics(arm: ArmChain, joint_pos: np.ndarray) -> ArmPoses:
    """Pose the arm links for every frame of ``joint_pos`` ``(T, 7)`` with ``mj_kinematics`` on the chain model.

    Compiles :attr:`ArmChain.xml` (a plain ``mujoco.MjModel``, no robosuite) and runs forward kinematics once
    per frame ahead of playback (~1 ms per 100 frames).

    Raises:
        SceneGeometryError: ``joint_pos`` is not ``(T, n_joints)`` or the chain does not compile.
    """
    import mujoco

    q = np.asarray(joint_pos, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != len(arm.joints):
        raise SceneGeometryError(f"joint_pos must be (T, {len(arm.joints)}), got {q.shape}")
    try:
        model = mujoco.MjModel.from_xml_string(arm.xml)
    except ValueError as exc:
        raise SceneGeometryError(f"the cached arm chain does not compile: {exc}") from exc
    data = mujoco.MjData(model)
    ids = np.array([model.body(n).id for n in (*arm.links, "grip")])
    qpos, xpos, xquat = data.qpos, data.xpos, data.xquat  # views into MjData, valid for its lifetime
    t = q.shape[0]
    pos = np.empty((t, len(ids), 3))
    wxyz = np.empty((t, len(ids), 4))
    for i in range(t):
        qpos[:] = q[i]
        mujoco.mj_kinematics(model, data)
        pos[i] = xpos[ids]
        wxyz[i] = xquat[ids]
    link_pos, link_wxyz = pos[:, :-1], wxyz[:, :-1]
    grip_pos, grip_wxyz = pos[:, -1], wxyz[:, -1]
    return ArmPoses(link_pos, link_wxyz, grip_pos, grip_wxyz)


# ---------------------------------------------------------------------------------------------------------
# Cache


def cache_dir() -> Path:
    """Where geometry caches live: ``$STEER_CACHE_DIR/viewer`` or ``~/.cache/steer/viewer``."""
    base = os.environ.get("STEER_CACHE_DIR")
    return Path(base) / "viewer" if base else Path.home() / ".cache" / "steer" / "viewer"


def cache_key(scene: str) -> str:
    """Hash of everything the extracted geometry depends on (scene, versions, scene module sources)."""
    from importlib import metadata

    import sim_scenes

    h = hashlib.sha256(f"{scene}|{GEOMETRY_VERSION}".encode())
    for dist in ("robosuite", "mujoco"):
        try:
            h.update(f"|{dist}={metadata.version(dist)}".encode())
        except metadata.PackageNotFoundError:
            h.update(f"|{dist}=none".encode())
    pkg = Path(sim_scenes.__file__).parent
    for src in (pkg / "tabletop.py", pkg / "objects.py", Path(__file__)):
        if src.is_file():
            h.update(src.read_bytes())
    return h.hexdigest()[:16]


def scene_geometry(scene: str, use_cache: bool = True, env: Any = None) -> SceneGeometry:
    """The geometry of scene ``scene``, from the cache when it is current, else extracted (and cached).

    ``env`` (a built ``TabletopEnv`` of that scene) is read instead of building one on a cache miss.

    Raises:
        SceneGeometryError: the scene is unknown or cannot be built.
    """
    path = cache_dir() / f"{scene}-{cache_key(scene)}.npz"
    if use_cache and path.is_file():
        try:
            return SceneGeometry.load(path)
        except _UNREADABLE:
            pass  # stale or corrupt: rebuild below
    geometry = extract_geometry(scene, env=env)
    if use_cache:
        with contextlib.suppress(OSError):  # read-only home: work without the cache
            _save_evicting(geometry, path)
    return geometry


def _save_evicting(geometry: SceneGeometry, path: Path) -> None:
    """Save ``geometry`` to ``path`` and delete the scene's entries under other (stale) keys."""
    geometry.save(path)
    for old in path.parent.glob(f"{geometry.scene}-*.npz"):
        if old != path and len(old.stem) == len(path.stem):
            with contextlib.suppress(OSError):
                old.unlink()


def save_rollout_geometry(rollout_dir: str | Path, scene: str, env: Any) -> Path | None:
    """Write the geometry of ``env`` (a built ``TabletopEnv``) into a rollout directory, compressed (~2 MB).

    Read from the environment the rollout was recorded in, so it is right for customised scenes too; takes
    ~0.2 s (mostly compression). Returns the file written, or ``None`` on any failure (a recording must not
    fail on its viewer geometry: the viewer then falls back to the cache or a build).
    """
    try:
        path = Path(rollout_dir) / ROLLOUT_GEOMETRY_FILE
        extract_geometry(scene, env=env).save(path, compress=True)
        return path
    except Exception:  # noqa: BLE001 - an optimisation of viewing, never a reason to lose the recording
        return None


def rollout_geometry(rollout_dir: str | Path, source: str = "rollout") -> SceneGeometry | None:
    """The geometry a rollout directory (or a dataset's ``meta/``) carries (:data:`ROLLOUT_GEOMETRY_FILE`), or
    ``None`` when it has none or an unreadable one (another geometry version, a truncated file). ``source``
    labels the result (:attr:`SceneGeometry.source`)."""
    path = Path(rollout_dir) / ROLLOUT_GEOMETRY_FILE
    if not path.is_file():
        return None
    try:
        return SceneGeometry.load(path, source=source)
    except _UNREADABLE:
        return None


def warm_cache(scene: str, env: Any) -> bool:
    """Fill the cache for ``scene`` from an already built ``TabletopEnv`` ``env`` unless it is current.

    Called by the rollout recorder (``skills_api``) so that viewing a recording never builds robosuite.
    Returns whether the cache holds the scene afterwards; never raises (a read-only home, an unknown scene or
    an extraction failure just leave the cache cold).
    """
    try:
        if scene not in known_scenes():
            return False
        from sim_scenes.tabletop import scene_config

        preset, built = scene_config(scene), env.config
        if tuple(built.objects) != tuple(preset.objects) or built.n_balls != preset.n_balls:
            return False  # a customised scene: the preset's cache entry must not hold its geometry
        path = cache_dir() / f"{scene}-{cache_key(scene)}.npz"
        if path.is_file():
            return True
        _save_evicting(extract_geometry(scene, env=env), path)
        return True
    except Exception:  # noqa: BLE001 - a cache is an optimisation; recording must not fail on it
        return False


def known_scenes() -> list[str]:
    """Scene presets the viewer can build."""
    from sim_scenes.tabletop import SCENE_NAMES

    return list(SCENE_NAMES)


def guess_scene(object_names: list[str]) -> str | None:
    """The preset whose objects include all of ``object_names`` (for datasets that do not name their scene)."""
    if not object_names:
        return None
    from sim_scenes.tabletop import scene_config

    wanted = {n.replace("_", " ") for n in object_names}
    for scene in known_scenes():
        names = {o.name for o in scene_config(scene).objects}
        if wanted <= names:
            return scene
    return None
