"""Distractor objects: extra robosuite primitives added to a scene's MJCF, placed at free spots.

The MJCF edit (:func:`add_distractors`) appends ``count`` free bodies ``distractor<k>_main``
(a robosuite ``BoxObject`` or ``CylinderObject``: a collision geom ``distractor<k>_g0`` and a
visual geom ``distractor<k>_g0_vis``, joint ``distractor<k>_joint0``) to the world body, parked
far from the scene. :func:`place_distractors` then, at every reset, gives each one a seeded colour,
size scale and yaw and puts it at a seeded free spot on the support the task objects rest on:

- on that support under its whole footprint (rays cast down at its centre and rim hit the
  support's height, not an object, a fixture, the robot or the table edge);
- ``clearance`` metres from every task object and fixture standing on the support, every goal
  region and every other distractor;
- within the arm's reach (0.3 to 0.8 m from the robot base, in front of it);
- inside the policy camera's image, 4% away from its borders.

Example:
    >>> xml = add_distractors(env.raw_env.model.get_xml(), Distractor())  # doctest: +SKIP
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING, Final, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from spr_reference.sim.perturbable import PerturbationTarget

__all__ = ["DistractorShape", "NoFreeSpotError", "add_distractors", "distractor_names", "place_distractors"]

_PARK: Final = (10.0, 10.0, 1.0)  # where the bodies wait, far from every scene, until placed
_REACH: Final = (0.3, 0.8)
_MAX_TRIES: Final = 600
_VIEW_MARGIN: Final = 0.04
_SUPPORT_TOLERANCE: Final = 0.01


class DistractorShape(Protocol):
    """What shapes the MJCF (the :class:`~spr_reference.conditions.perturbations.Distractor` fields)."""

    @property
    def shape(self) -> Literal["box", "cylinder"]: ...
    @property
    def half_size(self) -> tuple[float, float, float]: ...
    @property
    def count(self) -> int: ...
    @property
    def friction(self) -> float: ...
    @property
    def density(self) -> float: ...
    @property
    def scale(self) -> tuple[float, float]: ...
    @property
    def clearance(self) -> float: ...
    @property
    def spread(self) -> float: ...


class NoFreeSpotError(RuntimeError):
    """No spot satisfied the distractor's constraints (a crowded scene or a large distractor)."""


def distractor_names(k: int) -> tuple[str, str, str, str]:
    """Body, joint, collision geom and visual geom names of distractor ``k``."""
    base = f"distractor{k}"
    return f"{base}_main", f"{base}_joint0", f"{base}_g0", f"{base}_g0_vis"


def add_distractors(xml: str, spec: DistractorShape) -> str:
    """``xml`` with ``spec.count`` distractor bodies appended to its world body (parked)."""
    from spr_reference.sim._backend import robosuite

    robosuite()
    from robosuite.models.objects import BoxObject, CylinderObject

    root = ET.fromstring(xml)
    world = root.find("worldbody")
    if world is None:
        raise ValueError("the MJCF has no <worldbody>")
    hx, hy, hz = spec.half_size
    friction = [spec.friction, 0.005, 0.0001]
    for k in range(spec.count):
        name = f"distractor{k}"
        rgba = [0.5, 0.5, 0.5, 1.0]
        if spec.shape == "box":
            obj = BoxObject(name=name, size=[hx, hy, hz], rgba=rgba, friction=friction, density=spec.density)
        else:
            obj = CylinderObject(name=name, size=[hx, hz], rgba=rgba, friction=friction, density=spec.density)
        body = obj.get_obj()
        body.set("pos", " ".join(f"{v:g}" for v in (_PARK[0] + k, _PARK[1], _PARK[2])))
        world.append(body)
    return ET.tostring(root, encoding="unicode")


def place_distractors(env: PerturbationTarget, spec: DistractorShape, rng: np.random.Generator) -> None:
    """Recolour, rescale and place every distractor of ``spec`` (see the module docstring).

    Raises:
        NoFreeSpotError: no free spot was found in 600 tries.
    """
    support = _support_height(env)
    obstacles = _obstacles(env, support)
    taken: list[tuple[NDArray[np.float64], float]] = []
    centre = np.mean([env.object_pose(n).pos[:2] for n in env.movable_objects()], axis=0)
    for k in range(spec.count):
        body, joint, g_col, g_vis = distractor_names(k)
        low, high = sorted(spec.scale)
        scale = float(rng.uniform(low, high))
        colour = rng.uniform(0.05, 1.0, size=3)
        env.scale_body(body, (g_col, g_vis), scale, np.concatenate([colour, [1.0]]))
        hx, hy, hz = (np.asarray(spec.half_size) * scale).tolist()
        radius = math.hypot(hx, hy) if spec.shape == "box" else hx
        xy = _free_spot(
            env, rng, centre, spec.spread, support, (radius, hz), obstacles, taken, spec.clearance
        )
        yaw = float(rng.uniform(0.0, 2.0 * math.pi))
        pose = [xy[0], xy[1], support + hz + 0.002, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        env.set_free_joint(joint, np.array(pose))
        taken.append((xy, radius))
    env.forward()


def _support_height(env: PerturbationTarget) -> float:
    """Height of the surface the task's free objects rest on (the lowest one under them)."""
    heights = []
    for name in env.movable_objects():
        pos = env.object_pose(name).pos
        body = env.body_id(name)
        z, _ = env.ray_down(pos[:2], float(pos[2]), exclude=body)
        if math.isfinite(z):
            heights.append(z)
    if not heights:
        raise NoFreeSpotError(f"task {env.task.name!r} has no free object resting on a surface")
    return float(min(heights))


def _obstacles(
    env: PerturbationTarget, support: float
) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Horizontal boxes ``(low_xy, high_xy)`` of what stands on the support: objects, fixtures,
    goal regions."""
    boxes = []
    for name in env.object_names:
        ext = env.object_extents(name)
        if ext.high[2] > support + 0.005:
            boxes.append((ext.low[:2], ext.high[:2]))
    for goal in env.goals:
        if goal.target and goal.target not in env.object_names:
            try:
                pos = env.target_pos(goal.target)
            except KeyError:
                continue
            boxes.append((pos[:2] - 0.05, pos[:2] + 0.05))
    return boxes


def _free_spot(
    env: PerturbationTarget,
    rng: np.random.Generator,
    centre: NDArray[np.float64],
    spread: float,
    support: float,
    footprint: tuple[float, float],
    obstacles: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
    taken: list[tuple[NDArray[np.float64], float]],
    clearance: float,
) -> NDArray[np.float64]:
    radius, half_height = footprint
    base = env.robot_base_pos[:2]
    side = env.config.image_size
    margin = _VIEW_MARGIN * side
    rim = [np.array([math.cos(a), math.sin(a)]) for a in np.linspace(0, 2 * math.pi, 8, endpoint=False)]
    for _ in range(_MAX_TRIES):
        xy = centre + rng.uniform(-spread, spread, size=2)
        reach = float(np.linalg.norm(xy - base))
        if not (_REACH[0] <= reach <= _REACH[1]) or xy[0] < base[0] + 0.2:
            continue
        if any(_box_distance(xy, low, high) < radius + clearance for low, high in obstacles):
            continue
        if any(np.linalg.norm(xy - other) < radius + r + clearance for other, r in taken):
            continue
        points = [xy, *(xy + radius * v for v in rim)]
        if any(abs(env.ray_down(p, support + 0.5)[0] - support) > _SUPPORT_TOLERANCE for p in points):
            continue
        corners = [
            np.array([p[0], p[1], z]) for p in points[1:] for z in (support, support + 2 * half_height)
        ]
        seen = [env.project(c) for c in corners]
        if all(
            p.depth > 0 and margin <= p.col < side - margin and margin <= p.row < side - margin for p in seen
        ):
            return xy
    raise NoFreeSpotError(
        f"no free spot for a distractor of radius {radius:.3f} m in task {env.task.name!r} "
        f"after {_MAX_TRIES} tries (clearance {clearance} m, spread {spread} m)"
    )


def _box_distance(xy: NDArray[np.float64], low: NDArray[np.float64], high: NDArray[np.float64]) -> float:
    gap = np.maximum(np.maximum(low - xy, xy - high), 0.0)
    return float(np.linalg.norm(gap))
