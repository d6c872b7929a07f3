"""Where the scripted expert grasps, carries and releases the object of a goal.

:class:`Placement` is the geometry of the expert's plan, read from the scene: the pick plan
(:func:`~spr_reference.expert.grasp.plan_pick`), the hold offset between hand and object, the carry
and retreat heights, the release point over (or, for tall objects going *in*, inside) the target.
The phase machine (:mod:`~spr_reference.expert.scripted`) passes what it holds: the current pick
plan and whether the object is in the hand. The only state kept here is the pose of the hand at
reset (the grasp keeps its orientation) and the rim-grasp offset measured while holding.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Final

import numpy as np
from numpy.typing import NDArray

from spr_reference.expert.grasp import TILTED, PickPlan, plan_pick

if TYPE_CHECKING:
    from spr_reference.expert.config import ExpertConfig
    from spr_reference.sim.env import Goal, SimEnv

__all__ = ["Placement"]

_TALL_FRACTION: Final = 0.75  # objects taller than this share of a container's depth go in lowered
_FLOOR_MARGIN: Final = 0.03  # release height of a lowered object's bottom above the container's bottom


class Placement:
    """The geometry of the expert's plan over one env (see the module docstring)."""

    def __init__(self, env: SimEnv, config: ExpertConfig) -> None:
        self.env: Final = env
        self.config: Final = config
        self.init_rot = np.eye(3)
        self.init_finger = np.array([0.0, 1.0, 0.0])
        self._xy_offset = np.zeros(2)

    def reset(self) -> None:
        """Record the hand's current orientation as the one grasps keep; forget the rim offset."""
        self.init_rot = self.env.grip_rotation.copy()
        self.init_finger = self.env.finger_axis()
        self._xy_offset = np.zeros(2)

    def plan_pick(self, goal: Goal) -> PickPlan:
        """A fresh pick plan for the object of ``goal`` from where it lies now."""
        return plan_pick(
            self.env,
            goal,
            init_rotation=self.init_rot,
            init_finger=self.init_finger,
            approach_height=self.config.approach_height,
        )

    def hold_offset(self, goal: Goal, pick: PickPlan | None, holding: bool) -> float:
        """Grip-site height above the object's bottom (measured while ``holding``, else planned)."""
        if pick is not None and holding:
            return float(self.env.grip_pos[2] - self.env.object_extents(goal.obj).low[2])
        return (pick if pick is not None else self.plan_pick(goal)).hold_offset

    def hold_xy(self, goal: Goal, pick: PickPlan | None, holding: bool) -> NDArray[np.float64]:
        """Grip-site minus object-centre offset in the plane (non-zero for rim grasps)."""
        if holding:
            # A vessel carried tilted tips upright about its low edge, ending near its base centre.
            tilted = pick is not None and pick.object_rot[2, 2] <= TILTED
            env = self.env
            centre = env.object_pose(goal.obj).pos if tilted else env.object_extents(goal.obj).center
            self._xy_offset = env.grip_pos[:2] - centre[:2]
        return self._xy_offset

    def target_top(self, goal: Goal) -> float:
        """Height of the top of the goal's target."""
        return float(self.env.object_extents(_target(goal)).high[2])

    def carry_height(self, goal: Goal, pick: PickPlan | None, holding: bool) -> float:
        """Grip-site height for transport: over the higher of object and target, plus clearance."""
        obj_low = (pick if pick is not None else self.plan_pick(goal)).ground
        base = max(obj_low, self.target_top(goal)) if goal.target else obj_low
        return base + self.hold_offset(goal, pick, holding) + self.config.clearance

    def release_point(self, goal: Goal, pick: PickPlan | None, holding: bool) -> NDArray[np.float64]:
        """Where the grip site opens the gripper over (or in) the target."""
        target = self.env.target_pos(_target(goal)).copy()
        target[:2] += self.hold_xy(goal, pick, holding)
        target[2] = self.release_bottom(goal) + self.hold_offset(goal, pick, holding)
        return target

    def release_bottom(self, goal: Goal) -> float:
        """Height of the object's bottom at release: just above the target's top, except that a
        tall object going *in* a container is lowered to near its floor (dropped from the rim it
        tilts and lodges on the rim or stays wedged in the open fingers)."""
        top = self.target_top(goal)
        if goal.relation == "in":
            ext = self.env.object_extents(goal.obj)
            floor = float(self.env.object_extents(_target(goal)).low[2]) + _FLOOR_MARGIN
            if float(ext.high[2] - ext.low[2]) > _TALL_FRACTION * (top - floor):
                return floor
        return top + 0.015

    def future_release(self, goal: Goal, pick: PickPlan) -> NDArray[np.float64]:
        """The release point of a goal not started yet (planned hold offset, no rim offset)."""
        target = self.env.target_pos(_target(goal)).copy()
        target[2] = self.release_bottom(goal) + pick.hold_offset
        return target

    def retreat_height(self, goal: Goal, pick: PickPlan | None, holding: bool) -> float:
        """Grip-site height the hand rises to after releasing."""
        return float(self.release_point(goal, pick, holding)[2]) + 0.06

    @staticmethod
    def lift_point(pos: NDArray[np.float64], pick: PickPlan | None) -> NDArray[np.float64]:
        """Where a lift goal ends: 15 cm above the grasp (or above ``pos`` without a plan)."""
        base = pick.grasp if pick is not None else pos
        return np.array([base[0], base[1], base[2] + 0.15])


def _target(goal: Goal) -> str:
    if goal.target is None:
        raise ValueError(f"goal {goal} has no target to place the object at")
    return goal.target
