"""What the scripted expert says: the perfect SPR answer for its current state.

Each pick-and-place goal left is two subtasks, ``pick up the <object>`` and ``place it in|on the
<target>`` (lift: ``lift it up``), each with the projected grip site where it ends; the
trajectory samples the planned path from the grip site to the next subtask's point.

Example:
    >>> describe("basket_1_contain_region"), describe("cubeA")
    ('basket', 'red cube')
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Final

import numpy as np
from numpy.typing import NDArray

from progress_monitor import Plan, Point, Subtask
from spr_reference.sim.phases import HOLDING, Phase

if TYPE_CHECKING:
    from spr_reference.sim.env import Goal, Observation, SimEnv
    from spr_reference.sim.expert import ExpertConfig
    from spr_reference.sim.grasp import PickPlan

__all__ = ["SprAnswers", "describe"]

_TABLE_PREFIX = re.compile(
    r"^(?:main_table|kitchen_table|living_room_table|study_table|coffee_table|floor|table)_"
)
_ROBOSUITE_NAMES: Final = {"cube": "red cube", "cubeA": "red cube", "cubeB": "green cube"}


def describe(name: str) -> str:
    """A short human name for a LIBERO object or region (``"basket_1_contain_region"`` -> ``"basket"``)."""
    if name in _ROBOSUITE_NAMES:
        return _ROBOSUITE_NAMES[name]
    text = _TABLE_PREFIX.sub("", name)
    text = re.sub(r"_(?:contain_)?region$", "", text)
    text = re.sub(r"_\d+", "", text)
    return " ".join(text.replace("_", " ").split()) or name


class SprAnswers:
    """The answer-writing half of :class:`~spr_reference.sim.expert.ScriptedExpert`.

    A base class of the expert only: it reads the expert's state (phase, goal, pick plan, the
    slide out from under an overhang) and its placement geometry.
    """

    _phase: Phase | None
    _goal_index: int
    _pick: PickPlan | None
    _init_pos: NDArray[np.float64]

    if TYPE_CHECKING:

        @property
        def env(self) -> SimEnv: ...
        @property
        def config(self) -> ExpertConfig: ...
        @property
        def _goals(self) -> tuple[Goal, ...]: ...

        def _plan_pick(self, goal: Goal) -> PickPlan: ...
        def _release_point(self, goal: Goal) -> NDArray[np.float64]: ...
        def _future_release(self, goal: Goal, pick: PickPlan) -> NDArray[np.float64]: ...
        def _carry_height(self, goal: Goal) -> float: ...
        def _retreat_height(self, goal: Goal) -> float: ...
        def _lift_point(self, pos: NDArray[np.float64]) -> NDArray[np.float64]: ...
        def _slide_end(self) -> NDArray[np.float64] | None: ...

    def _answer(self, obs: Observation, actions: NDArray[np.float64]) -> Plan:
        subtasks: list[Subtask] = []
        phase = self._phase
        for index in range(self._goal_index, len(self._goals)):
            goal = self._goals[index]
            current = index == self._goal_index and phase is not None
            pick = self._pick if current and self._pick is not None else self._plan_pick(goal)
            grasped = current and phase in (HOLDING | {Phase.RELEASE, Phase.RETREAT})
            placed = current and phase in (Phase.RELEASE, Phase.RETREAT)
            if not grasped:
                subtasks.append(Subtask(f"pick up the {describe(goal.obj)}", self._grid(pick.grasp)))
            if goal.relation == "lift":
                if not (current and phase is Phase.DONE):
                    lifted = pick.grasp + np.array([0.0, 0.0, 0.15])
                    subtasks.append(Subtask("lift it up", self._grid(lifted)))
                continue
            if not placed:
                word = "in" if goal.relation == "in" else "on"
                release = self._release_point(goal) if current else self._future_release(goal, pick)
                subtasks.append(
                    Subtask(f"place it {word} the {describe(goal.target or '')}", self._grid(release))
                )
        waypoints = self._waypoints(obs.eef_pos)
        return Plan(
            count=len(subtasks),
            subtasks=tuple(subtasks),
            trajectory=self._trajectory([obs.eef_pos, *waypoints]),
            actions=tuple(tuple(float(v) for v in row) for row in actions),
        )

    def _waypoints(self, pos: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        phase, pick = self._phase, self._pick
        if phase is Phase.REWIND:
            return [np.array([pos[0], pos[1], max(pos[2], self._init_pos[2])]), self._init_pos]
        if phase is None or phase is Phase.DONE or pick is None:
            return []
        goal = self._goals[self._goal_index]
        if phase is Phase.APPROACH:
            return [pick.pregrasp, pick.grasp]
        if phase in (Phase.DESCEND, Phase.GRASP):
            return [pick.grasp]
        exit_point = self._slide_end() if phase is Phase.LIFT else None
        start = pos if exit_point is None else exit_point
        lead = [] if exit_point is None else [exit_point]
        if goal.relation == "lift":
            return [*lead, self._lift_point(start)]
        release = self._release_point(goal)
        carry = self._carry_height(goal)
        if phase is Phase.LIFT:
            rise = np.array([start[0], start[1], carry])
            return [*lead, rise, np.array([release[0], release[1], carry]), release]
        if phase is Phase.TRANSPORT:
            return [np.array([release[0], release[1], carry]), release]
        if phase in (Phase.LOWER, Phase.RELEASE):
            return [release]
        nxt = self._goal_index + 1
        if nxt < len(self._goals):
            future = self._plan_pick(self._goals[nxt])
            return [np.array([pos[0], pos[1], self._retreat_height(goal)]), future.pregrasp, future.grasp]
        return [np.array([pos[0], pos[1], self._retreat_height(goal)])]

    def _trajectory(self, polyline: list[NDArray[np.float64]]) -> tuple[Point, ...]:
        pts = np.stack(polyline)
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        total = float(seg.sum())
        n = self.config.trajectory_points
        if total < 1e-6 or n == 1:
            samples = pts[:1]
        else:
            cum = np.concatenate([[0.0], np.cumsum(seg)])
            at = np.linspace(0.0, total, n)
            samples = np.stack([np.interp(at, cum, pts[:, k]) for k in range(3)], axis=1)
        out: list[Point] = []
        for p in samples:
            q = self._grid(p)
            if not out or out[-1] != q:
                out.append(q)
        return tuple(out)

    def _grid(self, point: NDArray[np.float64]) -> Point:
        return self.env.project(np.asarray(point, dtype=np.float64)).clamped_grid()
