"""Tabletop objects built from primitive geoms, with the geometry the demonstrators need to grasp them.

Every object is a robosuite ``CompositeObject`` (boxes, cylinders, spheres under one free body), so it needs no
mesh assets and its collision shape is exactly what is drawn. Each :class:`ObjectSpec` says what the object is
(``kind``), what it is called in language (``name``, e.g. "pink cup"), its colour and a size scale.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Named colours usable in object names ("pink cup").
COLORS: dict[str, tuple[float, float, float, float]] = {
    "pink": (0.95, 0.45, 0.65, 1.0),
    "blue": (0.2, 0.4, 0.9, 1.0),
    "red": (0.85, 0.15, 0.12, 1.0),
    "green": (0.2, 0.7, 0.3, 1.0),
    "yellow": (0.95, 0.85, 0.2, 1.0),
    "orange": (0.95, 0.55, 0.1, 1.0),
    "white": (0.92, 0.92, 0.92, 1.0),
    "black": (0.12, 0.12, 0.12, 1.0),
    "brown": (0.55, 0.35, 0.2, 1.0),
    "gray": (0.5, 0.5, 0.55, 1.0),
    "purple": (0.55, 0.3, 0.75, 1.0),
}

#: Object kinds and the grasp approaches each allows (the way a careful operator would grasp it).
KIND_APPROACHES: dict[str, tuple[str, ...]] = {
    "cup": ("top-down", "side", "diagonal"),
    "can": ("top-down", "side", "diagonal"),
    "bowl": ("top-down",),
    "kettle": ("top-down",),  # the handle arches above the body: only reachable from the top
    "potted_plant": ("side",),  # around the pot, below the plant
    "fruit": ("top-down", "diagonal"),
    "block": ("top-down",),
}


def default_grasp(kind: str) -> str:
    """The approach a task that names none grasps ``kind`` with (the stub planner's programs, the move-near
    evaluation): from the side where the kind allows it, else from the top (an unknown kind too)."""
    return "side" if "side" in KIND_APPROACHES.get(kind, ()) else "top-down"


#: Kinds that can be stood upright or laid down (reoriented in the hand).
REORIENTABLE: tuple[str, ...] = ("cup", "can")


@dataclass(frozen=True)
class ObjectSpec:
    """One named object in a scene.

    Attributes:
        name: what language calls it, e.g. ``"pink cup"``; also its identity in observations.
        kind: one of :data:`KIND_APPROACHES`.
        color: a key of :data:`COLORS` (or an RGBA tuple).
        scale: uniform size scale (1.0 = the default dimensions below).
    """

    name: str
    kind: str
    color: str | tuple[float, float, float, float] = "gray"
    scale: float = 1.0

    @property
    def slug(self) -> str:
        """Identifier safe for MuJoCo names and feature names: ``pink_cup``."""
        return self.name.replace(" ", "_")

    @property
    def rgba(self) -> tuple[float, float, float, float]:
        return COLORS[self.color] if isinstance(self.color, str) else tuple(self.color)


@dataclass(frozen=True)
class Geometry:
    """What a demonstrator needs to know about an object's shape (object frame, z up, origin at the base).

    Attributes:
        height: total height when upright.
        radius: radius of the graspable body (cylinder) or half-width (box/sphere).
        grasp_height_side: height of a side grasp above the base.
        grasp_height_top: height of the fingertip centre for a top-down grasp above the base.
        handle_yaw: for handled objects, the direction of the handle bar in the object frame (radians).
        avoid_geoms: geom name suffixes the gripper must not touch (the plant of a potted plant).
        wall_thickness: for open containers wider than the open gripper (a bowl), the wall a top-down grasp
            pinches (at the rim point nearest the robot) instead of closing around the body.
    """

    height: float
    radius: float
    grasp_height_side: float
    grasp_height_top: float
    handle_yaw: float | None = None
    avoid_geoms: tuple[str, ...] = field(default_factory=tuple)
    wall_thickness: float | None = None


def _cylinder_wall(prefix: str, radius: float, thickness: float, height: float, z0: float, n: int, rgba):
    """Box geoms approximating a cylindrical wall from ``z0`` to ``z0 + height``."""
    geoms = []
    width = radius * np.sin(np.pi / n) * 1.15
    r_mid = radius - thickness / 2
    for i in range(n):
        a = 2 * np.pi * i / n
        geoms.append(
            dict(
                type="box",
                size=(thickness / 2, width, height / 2),
                pos=(r_mid * np.cos(a), r_mid * np.sin(a), z0 + height / 2),
                quat=(np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)),
                name=f"{prefix}{i}",
                rgba=rgba,
            )
        )
    return geoms


def object_geoms(spec: ObjectSpec) -> tuple[list[dict], Geometry]:
    """Geoms (in the object's frame, base at z=0) and grasp geometry for ``spec``."""
    s, rgba, k = spec.scale, spec.rgba, spec.kind
    if k == "cup":
        r, h, t = 0.03 * s, 0.10 * s, 0.006 * s
        geoms = [dict(type="cylinder", size=(r, t / 2), pos=(0, 0, t / 2), name="bottom", rgba=rgba)]
        geoms += _cylinder_wall("wall", r, t, h - t, t, 12, rgba)
        return geoms, Geometry(h, r, 0.055 * s, h - 0.025 * s)
    if k == "bowl":
        r, h, t = 0.075 * s, 0.045 * s, 0.006 * s
        geoms = [dict(type="cylinder", size=(r, t / 2), pos=(0, 0, t / 2), name="bottom", rgba=rgba)]
        geoms += _cylinder_wall("wall", r, t, h - t, t, 16, rgba)
        return geoms, Geometry(h, r, h / 2, h - 0.015 * s, wall_thickness=t)
    if k == "can":
        r, h = 0.028 * s, 0.10 * s
        return [dict(type="cylinder", size=(r, h / 2), pos=(0, 0, h / 2), name="body", rgba=rgba)], Geometry(
            h, r, 0.055 * s, h - 0.025 * s
        )
    if k == "kettle":
        r, h = 0.065 * s, 0.085 * s
        bar_z, post_x, bar_r = h + 0.06 * s, 0.04 * s, 0.009 * s
        dark = COLORS["black"]
        geoms = [
            dict(type="cylinder", size=(r, h / 2), pos=(0, 0, h / 2), name="body", rgba=rgba),
            dict(
                type="box",
                size=(0.03 * s, 0.008 * s, 0.008 * s),
                pos=(r + 0.02 * s, 0, 0.6 * h),
                name="spout",
                rgba=rgba,
            ),
            dict(
                type="box",
                size=(0.008 * s, 0.008 * s, (bar_z - h) / 2),
                pos=(post_x, 0, (h + bar_z) / 2),
                name="post0",
                rgba=dark,
            ),
            dict(
                type="box",
                size=(0.008 * s, 0.008 * s, (bar_z - h) / 2),
                pos=(-post_x, 0, (h + bar_z) / 2),
                name="post1",
                rgba=dark,
            ),
            dict(
                type="box",
                size=(post_x + 0.008 * s, bar_r, bar_r),
                pos=(0, 0, bar_z),
                name="handle",
                rgba=dark,
            ),
        ]
        # The handle bar runs along the object's x axis: fingers must close across it (along y).
        return geoms, Geometry(bar_z + bar_r, r, h / 2, bar_z, handle_yaw=0.0)
    if k == "potted_plant":
        r, h = 0.03 * s, 0.08 * s
        leaf = COLORS["green"]
        geoms = [
            dict(type="cylinder", size=(r, h / 2), pos=(0, 0, h / 2), name="pot", rgba=rgba),
            dict(
                type="cylinder",
                size=(0.006 * s, 0.02 * s),
                pos=(0, 0, h + 0.02 * s),
                name="plant_stem",
                rgba=leaf,
            ),
            dict(type="sphere", size=(0.05 * s,), pos=(0, 0, h + 0.075 * s), name="plant_leaves", rgba=leaf),
        ]
        return geoms, Geometry(h + 0.125 * s, r, 0.04 * s, h, avoid_geoms=("plant_stem", "plant_leaves"))
    if k == "fruit":
        r = 0.03 * s
        return [dict(type="sphere", size=(r,), pos=(0, 0, r), name="body", rgba=rgba)], Geometry(
            2 * r, r, r, r + 0.005
        )
    if k == "block":
        r = 0.022 * s
        return [dict(type="box", size=(r, r, r), pos=(0, 0, r), name="body", rgba=rgba)], Geometry(
            2 * r, r, r, r + 0.004
        )
    raise ValueError(f"unknown object kind {k!r}; valid: {', '.join(KIND_APPROACHES)}")


def build_mujoco_object(spec: ObjectSpec, density: float = 300.0, friction: float = 1.5):
    """A robosuite ``CompositeObject`` for ``spec`` (imports robosuite, so call it only when building a scene)."""
    from robosuite.models.objects import CompositeObject

    geoms, geometry = object_geoms(spec)
    extent = max(abs(c) + max(g["size"]) for g in geoms for c in g["pos"][:2])
    return CompositeObject(
        name=spec.slug,
        total_size=(extent, extent, geometry.height / 2),
        geom_types=[g["type"] for g in geoms],
        geom_sizes=[tuple(g["size"]) for g in geoms],
        geom_locations=[tuple(np.array(g["pos"]) + np.array([0, 0, -geometry.height / 2])) for g in geoms],
        geom_quats=[tuple(g.get("quat", (1, 0, 0, 0))) for g in geoms],
        geom_names=[g["name"] for g in geoms],
        geom_rgbas=[tuple(g["rgba"]) for g in geoms],
        # Rolling friction (condim 6) keeps a lying can or cup from rolling away before it is grasped;
        # torsional friction keeps a held object from pivoting between the fingers while it is reoriented.
        geom_frictions=[(friction, 0.03, 0.002)] * len(geoms),
        geom_condims=[6] * len(geoms),
        density=density,
        locations_relative_to_center=True,
        obj_types="all",
    ), geometry
