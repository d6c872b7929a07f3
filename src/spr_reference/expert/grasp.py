"""Pick planning for the scripted expert: where to grasp an object, with which hand yaw.

Objects narrower than the open hand are taken across their narrowest horizontal direction, the
grasp slid along the long side when that keeps the hand clear of taller neighbours; open vessels
(bowls, mugs, cups, ramekins) and wide objects by the rim, on the side with most clearance, and a
vessel lying tilted at one of the two rim points where its wall is vertical. Inside a container
(a drawer) the rim side is also chosen so that the open fingers miss the container's walls.

Example:
    >>> rot, finger = env.grip_rotation, env.finger_axis()  # doctest: +SKIP
    >>> pick = plan_pick(env, env.goals[0], init_rotation=rot, init_finger=finger)  # doctest: +SKIP
    >>> pick.grasp, pick.pregrasp  # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

import numpy as np
from numpy.typing import NDArray

from spr_reference.expert.clearance import Prism, hand_clearance, object_prisms
from spr_reference.sim.geometry import Extents, narrowest_axis, rot_z, wrap_half_turn

if TYPE_CHECKING:
    from spr_reference.sim.env import Goal, SimEnv

__all__ = ["TILTED", "PickPlan", "box_distance", "is_rim_object", "obstacles", "plan_pick", "quat_matrix"]

MAX_GRASP_WIDTH: Final = 0.07  # wider objects are grasped by their rim
RIM_INSET: Final = 0.008  # grasp point inside the outer rim edge: on the wall itself
TILTED: Final = math.cos(math.radians(8.0))  # a vessel whose axis leans more than this is "tilted"
RIM_OBJECTS: Final = ("bowl", "mug", "cup", "ramekin")  # open vessels: grasp the rim, not the middle


@dataclass(frozen=True, slots=True)
class PickPlan:
    """Where and how the expert grasps one object.

    Attributes:
        grasp: grip-site position at the grasp (3,).
        pregrasp: grip-site position above it, where the descent starts (3,).
        rotation: grip-site rotation matrix for the grasp (3, 3).
        hold_offset: grip height above the object's bottom once grasped.
        ground: the object's bottom when the pick was planned.
        object_xy: the object's centre when the pick was planned (2,).
        object_rot: the object's rotation matrix when the pick was planned (3, 3).
    """

    grasp: NDArray[np.float64]
    pregrasp: NDArray[np.float64]
    rotation: NDArray[np.float64]
    hold_offset: float
    ground: float
    object_xy: NDArray[np.float64]
    object_rot: NDArray[np.float64]


def is_rim_object(name: str) -> bool:
    """Whether an object is an open vessel, grasped by its rim."""
    return any(word in name for word in RIM_OBJECTS)


def plan_pick(
    env: SimEnv,
    goal: Goal,
    *,
    init_rotation: NDArray[np.float64],
    init_finger: NDArray[np.float64],
    approach_height: float = 0.10,
) -> PickPlan:
    """Plan the grasp of ``goal.obj`` from the world state now.

    Args:
        env: the harness environment.
        goal: the goal whose object is picked.
        init_rotation: the grip-site rotation at the expert's reset (the yaw is applied to it).
        init_finger: the closing axis at the expert's reset.
        approach_height: pre-grasp height above the grasp point, metres.
    """
    ext = env.object_extents(goal.obj)
    axis, width = narrowest_axis(ext.corners, env.finger_axis())
    grasp = ext.center.copy()
    if width <= MAX_GRASP_WIDTH and not is_rim_object(goal.obj):
        grasp[2] = max(ext.low[2] + 0.012, min(ext.center[2], ext.high[2] - 0.02))
        grasp[:2] = _clear_grasp_point(env, goal, ext, grasp, axis)
    elif (tilted := _tilted_rim_point(env, goal, ext)) is not None:
        grasp, axis = tilted
    else:
        # Open vessels and wide objects: grasp the rim, fingers radial, on the side whose
        # hand footprint keeps the most clearance from taller neighbours (ties: the side
        # facing the robot base).
        grasp[:2] = _rim_point(env, goal, ext, float(ext.high[2] - 0.015))
        axis = np.array([*(grasp[:2] - env.object_pose(goal.obj).pos[:2]), 0.0])
        axis /= max(float(np.linalg.norm(axis)), 1e-9)
        grasp[2] = ext.high[2] - 0.015
    init_angle = math.atan2(init_finger[1], init_finger[0])
    yaw = wrap_half_turn(math.atan2(axis[1], axis[0]) - init_angle)
    rotation = rot_z(yaw) @ init_rotation
    pregrasp = grasp + np.array([0.0, 0.0, approach_height])
    return PickPlan(
        grasp,
        pregrasp,
        rotation,
        float(grasp[2] - ext.low[2]),
        float(ext.low[2]),
        ext.center[:2].copy(),
        quat_matrix(env.object_pose(goal.obj).quat),
    )


def _tilted_rim_point(
    env: SimEnv, goal: Goal, ext: Extents
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Rim grasp of a vessel lying tilted (on a support's edge): ``(grasp, closing axis)``.

    Of the rim, only the two points on the horizontal line through the rim's centre have a
    vertical wall a vertical hand can pinch; the one whose hand footprint keeps the most
    clearance is taken (ties: the robot side). ``None`` for an upright object.
    """
    if not is_rim_object(goal.obj):
        return None
    pose = env.object_pose(goal.obj)
    rot = quat_matrix(pose.quat)
    up = rot[:, 2]
    if up[2] > TILTED:
        return None
    local = (ext.corners - pose.pos) @ rot
    lo, hi = local.min(axis=0), local.max(axis=0)
    centre = pose.pos + rot @ np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), hi[2]])
    radius = max(0.25 * float(hi[0] - lo[0] + hi[1] - lo[1]) - RIM_INSET, 0.0)
    side = np.array([-up[1], up[0], 0.0])
    side /= max(float(np.linalg.norm(side)), 1e-9)
    toward = env.robot_base_pos - centre
    height = float(centre[2]) - 0.02
    near = obstacles(env, goal, ext, height)
    walls = _support_walls(env, goal, ext, height)
    best: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None
    for sign in (1.0, -1.0):
        u = sign * side
        point = centre + radius * u
        footprint = point[:2] + np.outer(np.linspace(-0.09, 0.09, 7), u[:2])
        clearance = min((box_distance(footprint, o) for o in near), default=1.0)
        clearance = min(clearance, hand_clearance(walls, point, u, height))
        score = min(clearance, 0.06) + (0.001 if float(u[:2] @ toward[:2]) > 0 else 0.0)
        if best is None or score > best[0]:
            best = (score, point, u)
    if best is None:  # unreachable: the loop runs twice
        raise RuntimeError("no tilted rim point")
    grasp = best[1] - np.array([0.0, 0.0, 0.02])
    return grasp, best[2]


def obstacles(env: SimEnv, goal: Goal, ext: Extents, height: float) -> list[Extents]:
    """Other objects rising above ``height`` that do not contain the object (its support)."""
    out = []
    for name in env.object_names:
        if name == goal.obj:
            continue
        other = env.object_extents(name)
        if other.high[2] > height and not _contains(other, ext):
            out.append(other)
    return out


def _contains(other: Extents, ext: Extents) -> bool:
    return bool(np.all((other.low[:2] <= ext.low[:2]) & (other.high[:2] >= ext.high[:2])))


def _support_walls(env: SimEnv, goal: Goal, ext: Extents, height: float) -> list[Prism]:
    """Collision geoms of the objects the object lies in (a drawer, a tray) that rise above
    ``height - 0.012``: walls the open hand can land on, which the whole-object boxes hide."""
    walls: list[Prism] = []
    for name in env.object_names:
        if name == goal.obj:
            continue
        other = env.object_extents(name)
        if other.high[2] > height - 0.012 and _contains(other, ext):
            walls.extend(p for p in object_prisms(env, name) if p.high > height - 0.012)
    return walls


def _clear_grasp_point(
    env: SimEnv, goal: Goal, ext: Extents, grasp: NDArray[np.float64], axis: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Slide the grasp along the object's long side so the hand clears taller neighbours.

    The Panda hand is long along the closing axis (about 18 cm) and thin across it; the
    candidates keep the fingers on the object, preferring the centre on ties.
    """
    near = obstacles(env, goal, ext, float(grasp[2]) + 0.02)
    if not near:
        return grasp[:2]
    side = np.array([-axis[1], axis[0]])
    proj = ext.corners[:, :2] @ side
    half = 0.5 * float(proj.max() - proj.min())
    along = np.linspace(-0.09, 0.09, 7)
    best, best_score = grasp[:2], -1.0
    for frac in (0.0, -0.3, 0.3, -0.55, 0.55):
        point = grasp[:2] + side * frac * half
        footprint = np.concatenate([point + np.outer(along, axis[:2]) + w * side for w in (-0.03, 0.0, 0.03)])
        clearance = min(box_distance(footprint, o) for o in near)
        score = min(clearance, 0.04) - 0.01 * abs(frac)
        if score > best_score:
            best, best_score = point, score
    return best


def _rim_point(env: SimEnv, goal: Goal, ext: Extents, height: float) -> NDArray[np.float64]:
    """The rim point whose hand footprint keeps the most clearance (ties: the robot side): 8
    directions; 16 inside a container, whose walls the open fingers must miss."""
    centre = env.object_pose(goal.obj).pos[:2]
    toward = env.robot_base_pos[:2] - centre
    base_angle = math.atan2(toward[1], toward[0])
    near = obstacles(env, goal, ext, height)
    walls = _support_walls(env, goal, ext, height)
    n = 16 if walls else 8
    best, best_score = centre, -1.0
    for k in range(n):
        angle = base_angle + k * 2 * math.pi / n
        u = np.array([math.cos(angle), math.sin(angle)])
        proj = ext.corners[:, :2] @ u
        point = centre + u * max(0.5 * float(proj.max() - proj.min()) - RIM_INSET, 0.0)
        footprint = point + np.outer(np.linspace(-0.09, 0.09, 7), u)
        clearance = min((box_distance(footprint, o) for o in near), default=1.0)
        if walls:
            clearance = min(clearance, hand_clearance(walls, np.array([*point, height]), u, height))
        score = min(clearance, 0.06) - 0.016 / n * min(k, n - k)  # prefer the robot side on ties
        if score > best_score:
            best, best_score = point, score
    return best


def quat_matrix(quat: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix of a unit quaternion ``(w, x, y, z)``."""
    w, x, y, z = (float(v) for v in quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def box_distance(points: NDArray[np.float64], box: Extents) -> float:
    """Smallest horizontal distance from ``points`` (n, 2) to the footprint of ``box``."""
    gap = np.maximum(np.maximum(box.low[:2] - points, points - box.high[:2]), 0.0)
    return float(np.min(np.linalg.norm(gap, axis=1)))
