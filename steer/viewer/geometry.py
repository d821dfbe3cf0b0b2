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
  the slide axis (``finger_axes``) it moves along with ``gripper_qpos``.

Arm links 1-7 are *not* extracted: recordings hold the end-effector pose, not the arm joints, so the viewer
draws the base, the gripper at the end-effector pose, the objects and the table. Planes (the floor) and the
arena walls are left out (the viewer draws a grid).

Building robosuite costs seconds (``robosuite.make`` ~1.7 s, more on a loaded machine), so the result is cached
as an ``.npz`` under ``$STEER_CACHE_DIR/viewer`` (default ``~/.cache/steer/viewer``), keyed by the scene name,
the installed robosuite/mujoco versions and the source of the scene modules and of this module: a changed
scene (or extractor) rebuilds.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from steer.viewer.errors import SceneGeometryError

#: Bumped when the extracted layout changes (invalidates caches).
GEOMETRY_VERSION = 1
#: MuJoCo geom types (``mjtGeom``) the viewer draws.
GEOM_KINDS = {2: "sphere", 3: "capsule", 4: "ellipsoid", 5: "cylinder", 6: "box", 7: "mesh"}
#: Colour drawn for white-tinted textured materials (the table's wood), which viser cannot texture.
TEXTURED_COLOR = (0.72, 0.6, 0.46)
STATIC_BODY_PREFIXES = ("table", "fixed_mount0_", "robot0_base", "robot0_link0")


@dataclass
class GeomSpec:
    """One visual geom, posed in its owner's frame.

    Attributes:
        name: scene-node-safe name, unique within its owner.
        owner: ``static``, ``object``, ``ball``, ``gripper`` or ``finger``.
        key: the object name, ball index or finger index (``""`` for static and gripper).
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
        from_cache: whether this came from the cache (not measured from a fresh build).
    """

    scene: str
    geoms: list[GeomSpec]
    meshes: dict[int, tuple[np.ndarray, np.ndarray]]
    object_names: list[str]
    n_balls: int
    finger_axes: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    finger_q0: np.ndarray = field(default_factory=lambda: np.zeros(2))
    from_cache: bool = False

    def owned(self, owner: str, key: str | None = None) -> list[GeomSpec]:
        """Geoms of ``owner`` (and ``key`` when given)."""
        return [g for g in self.geoms if g.owner == owner and (key is None or g.key == key)]

    @property
    def n_triangles(self) -> int:
        """Triangles over all drawn meshes (each mesh counted once per geom using it)."""
        return int(sum(self.meshes[g.mesh][1].shape[0] for g in self.geoms if g.mesh >= 0))

    # ---- cache -------------------------------------------------------------------------------------------
    def save(self, path: Path) -> None:
        """Write this geometry as one ``.npz`` (atomically: a temp file, then renamed)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        header = {
            "scene": self.scene,
            "geoms": [asdict(g) for g in self.geoms],
            "object_names": self.object_names,
            "n_balls": self.n_balls,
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
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.npz")
        np.savez(tmp, **arrays)
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path) -> SceneGeometry:
        """Read a geometry written by :meth:`save`."""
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
                from_cache=True,
            )


# ---------------------------------------------------------------------------------------------------------
# Extraction from the MuJoCo model


def _mat_to_wxyz(m: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(m, dtype=np.float64).reshape(9))
    return q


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
        rs = env._env

        def body_name(b: int) -> str:
            return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"

        def subtree(root: int) -> set[int]:
            out = {root}
            for b in range(model.nbody):
                p = b
                while p > 0:
                    if p in out:
                        out.add(b)
                        break
                    p = int(model.body_parentid[p])
            return out

        owner_of_body: dict[int, tuple[str, str, np.ndarray, np.ndarray]] = {}
        for name, obj in rs.scene_objects.items():
            root = model.body(obj.root_body).id
            ref = (data.xpos[root].copy(), data.xmat[root].reshape(3, 3).copy())
            for b in subtree(root):
                owner_of_body[b] = ("object", name, *ref)
        for i, ball in enumerate(rs.balls):
            root = model.body(ball.root_body).id
            ref = (data.xpos[root].copy(), data.xmat[root].reshape(3, 3).copy())
            for b in subtree(root):
                owner_of_body[b] = ("ball", str(i), *ref)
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
        groot = model.body(gripper.root_body).id
        for b in subtree(groot):
            owner_of_body.setdefault(b, ("gripper", "", *eef_ref))
        for fb, i in finger_roots.items():
            for b in subtree(fb):
                owner_of_body[b] = ("finger", str(i), *eef_ref)
        for b in range(model.nbody):
            if b not in owner_of_body and body_name(b).startswith(STATIC_BODY_PREFIXES):
                owner_of_body[b] = ("static", "", np.zeros(3), np.eye(3))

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
        return SceneGeometry(
            scene=scene,
            geoms=geoms,
            meshes=meshes,
            object_names=list(env.object_names),
            n_balls=len(rs.balls),
            finger_axes=finger_axes,
            finger_q0=finger_q0,
        )
    finally:
        if owned:
            env.close()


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
        except (SceneGeometryError, OSError, ValueError, KeyError):
            pass  # stale or corrupt: rebuild below
    geometry = extract_geometry(scene, env=env)
    if use_cache:
        with contextlib.suppress(OSError):  # read-only home: work without the cache
            geometry.save(path)
    return geometry


def known_scenes() -> list[str]:
    """Scene presets the viewer can build."""
    return ["tabletop", "tabletop_novel"]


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
