"""Collision geometry of the scene for the expert: per-geom footprints, finger clearance, and the
horizontal move that takes an object out from under an overhang (a drawer under a cabinet's top).

Whole-object bounding boxes are too coarse inside a container: a drawer's box holds the object,
so it counts as the support and its walls are invisible. Here each collision geom of the other
task objects is a vertical prism (the convex hull of its bounding box's footprint and its height
range), precise enough to see walls a few millimetres thick.

Example:
    >>> env = make_env("libero_spatial/4"); env.reset(3)  # doctest: +SKIP
    >>> exit_offset(env, "akita_black_bowl_1")  # 1.2 cm out of the drawer, then rise  # doctest: +SKIP
    array([0.0085, 0.0085])
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

import numpy as np
from numpy.typing import NDArray

from spr_reference.sim.geometry import geom_corners

if TYPE_CHECKING:
    from spr_reference.sim.env import SimEnv

__all__ = [
    "Prism",
    "Slide",
    "exit_offset",
    "hand_clearance",
    "hull",
    "object_prisms",
    "polygon_gap",
    "scene_prisms",
]

# The open Panda hand about its grip site (from its collision geoms' boxes), metres:
FINGER_REACH: Final = (0.028, 0.056)  # the open fingers span this far along the closing axis
FINGER_HALF_WIDTH: Final = 0.008  # half a finger's width across the closing axis
FINGER_DEPTH: Final = 0.012  # the fingertips' reach below the grip site
HAND_BOTTOM: Final = 0.024  # the hand's body (above the fingers) starts this far above the grip site
HAND_HALF: Final = (0.10, 0.032)  # half the hand body's length along / across the closing axis
EXIT_LIFT: Final = 0.006  # raise the object this much (off its floor) before sliding it out
_EXIT_PUSH: Final = 0.02  # the slide is commanded this far past its end
_EXIT_MARGIN: Final = 0.006  # horizontal clearance from an overhang before rising
_EXIT_STEP: Final = 0.004
_EXIT_REACH: Final = 0.08  # longest slide tried
_EXIT_DIRECTIONS: Final = 32
_OVERHANG_BAND: Final = 0.15  # geoms up to this far above the object's top block its rise


@dataclass(frozen=True, slots=True)
class Prism:
    """A collision geom seen from above: convex footprint ``hull`` (k, 2), heights ``low``..``high``."""

    hull: NDArray[np.float64]
    low: float
    high: float


def hull(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Convex hull of 2D points, counter-clockwise, shape ``(k, 2)`` (monotone chain)."""
    pts = np.unique(np.round(np.asarray(points, dtype=np.float64)[:, :2], 6), axis=0)
    if len(pts) < 3:
        return pts

    def half(seq: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        out: list[NDArray[np.float64]] = []
        for p in seq:
            while len(out) >= 2 and _cross(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.stack(lower[:-1] + upper[:-1])


def _cross(o: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _normals(poly: NDArray[np.float64]) -> NDArray[np.float64]:
    edges = np.roll(poly, -1, axis=0) - poly
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
    return np.asarray(
        normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12), dtype=np.float64
    )


def polygon_gap(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """Separation of two convex polygons along their best separating axis: > 0 apart (a lower
    bound of their distance), <= 0 overlapping (minus the smallest push that separates them)."""
    axes = np.concatenate([_normals(a), _normals(b)])
    pa, pb = a @ axes.T, b @ axes.T
    return float(np.max(np.maximum(pb.min(axis=0) - pa.max(axis=0), pa.min(axis=0) - pb.max(axis=0))))


def _point_distance(points: NDArray[np.float64], poly: NDArray[np.float64]) -> float:
    """Smallest distance from ``points`` (n, 2) to the convex polygon ``poly`` (0 inside)."""
    start, end = poly, np.roll(poly, -1, axis=0)
    seg = end - start
    rel = points[:, None, :] - start[None, :, :]
    t = np.clip(np.sum(rel * seg, axis=2) / np.maximum(np.sum(seg * seg, axis=1), 1e-12), 0.0, 1.0)
    dist = np.linalg.norm(rel - t[..., None] * seg, axis=2).min(axis=1)
    inside = np.all(np.einsum("nkd,kd->nk", rel, _normals(poly)) <= 0, axis=1)
    return float(np.min(np.where(inside, 0.0, dist)))


def _object_geoms(env: SimEnv, name: str) -> list[int]:
    """Collision geoms of a task object: those of the bodies robosuite names ``<name>_...``."""
    model = env.sim.model
    prefix = f"{name}_"
    bodies = {b for b in range(model.nbody) if (model.body_id2name(b) or "").startswith(prefix)}
    return [
        g
        for g in range(model.ngeom)
        if int(model.geom_bodyid[g]) in bodies and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]


def object_prisms(env: SimEnv, name: str) -> list[Prism]:
    """One prism per collision geom of the task object (or fixture) ``name``."""
    out = []
    for gid in _object_geoms(env, name):
        corners = geom_corners(env.sim, [gid])
        out.append(Prism(hull(corners), float(corners[:, 2].min()), float(corners[:, 2].max())))
    return out


def scene_prisms(env: SimEnv, exclude: str) -> list[Prism]:
    """The prisms of every task object (and fixture) but ``exclude``."""
    return [p for name in env.object_names if name != exclude for p in object_prisms(env, name)]


def hand_clearance(
    prisms: list[Prism], point: NDArray[np.float64], axis: NDArray[np.float64], height: float
) -> float:
    """Horizontal clearance of the open hand with its grip site at ``point`` (3,), closing along
    ``axis``, from the prisms it would meet coming down to ``height``: the fingers meet those
    rising above ``height - 0.012``, the hand's body those rising above ``height + 0.024``."""
    u = np.asarray(axis[:2], dtype=np.float64) / max(float(np.linalg.norm(axis[:2])), 1e-9)
    side = np.array([-u[1], u[0]])
    reach = np.linspace(*FINGER_REACH, 4)
    along = np.concatenate([reach, -reach])
    length = np.linspace(-HAND_HALF[0], HAND_HALF[0], 9)
    pads = np.concatenate([point[:2] + np.outer(along, u) + w * FINGER_HALF_WIDTH * side for w in (-1, 0, 1)])
    palm = np.concatenate([point[:2] + np.outer(length, u) + w * HAND_HALF[1] * side for w in (-1, 0, 1)])
    fingers = [p for p in prisms if p.high > height - FINGER_DEPTH]
    body = [p for p in fingers if p.high > height + HAND_BOTTOM]
    return min(
        min((_point_distance(pads, p.hull) for p in fingers), default=1.0),
        min((_point_distance(palm, p.hull) for p in body), default=1.0),
    )


def exit_offset(env: SimEnv, obj: str) -> NDArray[np.float64]:
    """Horizontal offset (2,) to slide ``obj`` by, just above its floor, before it can rise.

    Zero when nothing overhangs the object's footprint. Otherwise the shortest slide (32
    directions, 4 mm steps, up to 8 cm) that clears every overhang by 6 mm without running into
    a geom beside the object (a drawer's wall); zero if no such slide exists.
    """
    ext = env.object_extents(obj)
    shape = hull(ext.corners)
    bottom, top = float(ext.low[2]), float(ext.high[2])
    prisms = scene_prisms(env, obj)
    above = [top - 0.01 <= p.low < top + _OVERHANG_BAND for p in prisms]
    overhangs = [p for p, up in zip(prisms, above, strict=True) if up]
    if all(polygon_gap(shape, p.hull) >= _EXIT_MARGIN for p in overhangs):
        return np.zeros(2)
    slab_low, slab_high = bottom + EXIT_LIFT + 0.003, top + EXIT_LIFT
    walls = [  # beside the object, not already touching it
        p
        for p, up in zip(prisms, above, strict=True)
        if not up and p.high > slab_low and p.low < slab_high and polygon_gap(shape, p.hull) > 0
    ]
    best: NDArray[np.float64] = np.zeros(2)
    best_t = math.inf
    steps = np.arange(_EXIT_STEP, _EXIT_REACH + 1e-9, _EXIT_STEP)
    for k in range(_EXIT_DIRECTIONS):
        angle = 2 * math.pi * k / _EXIT_DIRECTIONS
        u = np.array([math.cos(angle), math.sin(angle)])
        for t in steps:
            if t >= best_t:
                break
            moved = shape + t * u
            if any(polygon_gap(moved, p.hull) <= 0 for p in walls):
                break
            if all(polygon_gap(moved, p.hull) >= _EXIT_MARGIN for p in overhangs):
                best, best_t = t * u, float(t)
                break
    return best


@dataclass(frozen=True, slots=True)
class Slide:
    """The slide of a grasped object out from under an overhang, grip site from ``start`` to
    ``end`` (3,): just off the floor, along the container's opening, before the object rises.

    Example:
        >>> slide = Slide.plan(env, "akita_black_bowl_1", env.grip_pos)  # doctest: +SKIP
        >>> slide is None  # nothing overhangs the bowl  # doctest: +SKIP
        False
    """

    start: NDArray[np.float64]
    end: NDArray[np.float64]

    @classmethod
    def plan(cls, env: SimEnv, obj: str, grip: NDArray[np.float64]) -> Slide | None:
        """The slide for ``obj`` grasped at grip-site position ``grip``; ``None`` when it can rise."""
        offset = exit_offset(env, obj)
        if not np.any(offset):
            return None
        start = np.asarray(grip, dtype=np.float64).copy()
        return cls(start, start + np.array([offset[0], offset[1], EXIT_LIFT]))

    def done(self, pos: NDArray[np.float64]) -> bool:
        """Whether the grip site at ``pos`` has come (to within 2 mm) to the slide's end."""
        offset = self.end[:2] - self.start[:2]
        length = float(np.linalg.norm(offset))
        return float((pos[:2] - self.start[:2]) @ offset) >= length * (length - 0.002)

    def command(self) -> NDArray[np.float64]:
        """The position to command: past the end, so the controller pushes through the object's
        friction and weight (a command at the end itself stalls a few millimetres short)."""
        offset = self.end[:2] - self.start[:2]
        push = offset / max(float(np.linalg.norm(offset)), 1e-9) * _EXIT_PUSH
        return np.array([self.end[0] + push[0], self.end[1] + push[1], self.end[2] + EXIT_LIFT])
