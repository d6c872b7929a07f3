"""The scripted SPR expert: a privileged-state waypoint state machine that also says what a
perfect See-Plan-Rewind model would say.

Per goal (pick ``obj``, put it in/on ``target``) the phases are approach, descend, grasp, lift,
transport, lower, release, retreat. The machine is reactive: it re-plans the pick when the
object is not held where it should be (a failed grasp, a drop, a knocked object), so faults
show up as count regressions in its answers, exactly as a trained model's would.

Inside a container whose opening lies under an overhang (a bowl in a drawer half under the
cabinet's top) the lift starts with a slide just above the floor along the opening until the
object is clear (:class:`~spr_reference.expert.clearance.Slide`), and the rim side is chosen so that
the open fingers miss the container's walls. Where to grasp, carry and release is
:mod:`spr_reference.expert.placement` (and :mod:`~spr_reference.expert.grasp`); this module keeps
the phases, the action chunks, and the plan left in the world (subtasks and the hand's path),
which :func:`~spr_reference.expert.answer.spr_answer` writes as the SPR answer.

It obeys its instruction: the task instruction, or the core's
:data:`~progress_monitor.REWIND_INSTRUCTION`, on which it opens
the gripper and moves back towards the end-effector pose it had at :meth:`ScriptedExpert.reset`
(the behaviour SPR learns from reversed demonstrations). When the task instruction returns it
re-plans from the world state. :func:`track_pose` and :func:`rewind_target` are the chunk and the
way back it uses, shared with :class:`~spr_reference.expert.home.HomeRewind`.

Over 400 lines: one state machine whose phases share the pick plan, the stall tracking and the
answer they write; split, each part would reach into the others' state.

Example:
    >>> env = make_env("lift")  # doctest: +SKIP
    >>> expert = ScriptedExpert(env)  # doctest: +SKIP
    >>> obs = env.reset(0); expert.reset()  # doctest: +SKIP
    >>> out = expert(obs, env.instruction)  # doctest: +SKIP
    >>> out.answer.count, out.actions.shape  # doctest: +SKIP
    (2, (8, 7))
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Final

import numpy as np
from numpy.typing import NDArray

from progress_monitor import REWIND_INSTRUCTION, Point
from spr_reference.expert.answer import describe, spr_answer
from spr_reference.expert.clearance import Slide
from spr_reference.expert.config import ExpertConfig, PolicyOutput
from spr_reference.expert.grasp import PickPlan, quat_matrix
from spr_reference.expert.phases import HOLDING, Phase
from spr_reference.expert.placement import Placement
from spr_reference.sim.geometry import rotation_error

if TYPE_CHECKING:
    from spr_reference.sim.env import Goal, Observation, SimEnv

__all__ = [
    "ExpertConfig",
    "Phase",
    "PolicyOutput",
    "ScriptedExpert",
    "describe",
    "rewind_target",
    "track_pose",
]

_POS_SCALE: Final = 0.05  # OSC_POSE: metres per unit of translation action
_ROT_SCALE: Final = 0.5  # OSC_POSE: radians per unit of rotation action
_REPLAN_SHIFT: Final = 0.03  # an object displaced this far before the grasp is picked anew
_REPLAN_TURN: Final = 0.25  # radians an object turns before the grasp (settling, tipping) to be picked anew
_REPLAN_DROP: Final = 0.02  # metres an object falls or rises before the grasp to be picked anew


class ScriptedExpert:
    """Privileged waypoint expert over a :class:`~spr_reference.sim.env.SimEnv`.

    Call :meth:`reset` after each ``env.reset``; then call the expert as a policy:
    ``expert(observation, instruction) -> PolicyOutput``.
    """

    def __init__(self, env: SimEnv, config: ExpertConfig | None = None) -> None:
        self.env: Final = env
        self.config: Final = config or ExpertConfig()
        self._place: Final = Placement(env, self.config)
        self._init_pos = np.zeros(3)
        self._goal_index = 0
        self._phase: Phase | None = None
        self._phase_start = 0
        self._pick: PickPlan | None = None
        self._last_pos: NDArray[np.float64] | None = None
        self._stall = 0
        self._grip_gap = 0.0
        self._slide: Slide | None = None  # out from under an overhang, before rising
        self._ready = False

    # -- public --------------------------------------------------------------------------------

    @property
    def phase(self) -> Phase | None:
        """The current phase (``None`` before the first query after a reset)."""
        return self._phase

    @property
    def goal_index(self) -> int:
        """Index of the goal being worked on."""
        return self._goal_index

    @property
    def initial_position(self) -> NDArray[np.float64]:
        """Grip-site position recorded at :meth:`reset` (the rewind target)."""
        return self._init_pos.copy()

    def reset(self) -> None:
        """Forget the episode; record the current end-effector pose as the initial one."""
        self._init_pos = self.env.grip_pos.copy()
        self._place.reset()
        self._goal_index = 0
        self._phase = None
        self._pick = None
        self._last_pos = None
        self._stall = 0
        self._grip_gap = 0.0
        self._slide = None
        self._ready = True

    def __call__(self, observation: Observation, instruction: str) -> PolicyOutput:
        """Answer one query: advance the state machine, plan a chunk, write the SPR answer."""
        if not self._ready:
            self.reset()
        step = observation.step
        if instruction.strip().lower() == REWIND_INSTRUCTION:
            self._set_phase(Phase.REWIND, step)
        else:
            if self._phase is Phase.REWIND:
                self._phase, self._pick = None, None
            self._advance(observation)
        self._track_stall(observation.eef_pos)
        target, rotation, grip = self._command(observation)
        actions = self._rollout(observation.eef_pos, target, rotation, grip)
        plan = spr_answer(
            self._subtasks_left(),
            [observation.eef_pos, *self._waypoints(observation.eef_pos)],
            actions,
            grid=self._grid,
            points=self.config.trajectory_points,
        )
        if self.config.answer_format == "text":
            from progress_monitor import format_plan

            return PolicyOutput(format_plan(plan), actions)
        return PolicyOutput(plan, actions)

    # -- state machine ---------------------------------------------------------------------------

    def _set_phase(self, phase: Phase, step: int) -> None:
        if phase is not self._phase:
            self._phase = phase
            self._phase_start = step
            self._stall = 0

    def _track_stall(self, pos: NDArray[np.float64]) -> None:
        if self._last_pos is not None and np.linalg.norm(pos - self._last_pos) < 0.001:
            self._stall += 1
        else:
            self._stall = 0
        self._last_pos = pos.copy()

    @property
    def _goals(self) -> tuple[Goal, ...]:
        return self.env.goals

    def _advance(self, obs: Observation) -> None:
        env, cfg, step = self.env, self.config, obs.step
        while self._goal_index < len(self._goals) and self._phase is None:
            goal = self._goals[self._goal_index]
            if goal.relation != "lift" and env.goal_done(goal) and not env.is_grasping(goal.obj):
                self._goal_index += 1
                continue
            self._pick = self._plan_pick(goal)
            self._set_phase(Phase.APPROACH, step)
        if self._goal_index >= len(self._goals):
            self._set_phase(Phase.DONE, step)
            return
        goal = self._goals[self._goal_index]
        pick = self._pick
        if pick is None:
            raise RuntimeError(f"expert has no pick plan in phase {self._phase} (goal {goal})")
        pos = obs.eef_pos
        in_phase = step - self._phase_start
        held = env.is_grasping(goal.obj) or (self._phase in HOLDING and self._carried(goal, pos))
        phase = self._phase
        if phase is Phase.LOWER and not held and _reached(pos, self._release_point(goal), 0.03):
            self._set_phase(Phase.RELEASE, step)
            return
        if phase in HOLDING and in_phase > 4 and not held:
            self._pick = self._plan_pick(goal)  # lost it: pick again from where it lies
            self._set_phase(Phase.APPROACH, step)
            return
        if phase in (Phase.APPROACH, Phase.DESCEND) and not held:
            ext = env.object_extents(goal.obj)
            moved = np.linalg.norm(ext.center[:2] - pick.object_xy)
            now = quat_matrix(env.object_pose(goal.obj).quat)
            turned = np.linalg.norm(rotation_error(pick.object_rot, now))
            fell = abs(float(ext.low[2]) - pick.ground) > _REPLAN_DROP
            if moved > _REPLAN_SHIFT or (phase is Phase.APPROACH and (turned > _REPLAN_TURN or fell)):
                # knocked away, tipped over or still falling (not a nudge by the fingers): plan again
                self._pick = self._plan_pick(goal)
                self._set_phase(Phase.APPROACH, step)
                return
        if phase is Phase.APPROACH:
            if _reached(pos, pick.pregrasp, 0.015) and self._rot_ok(0.12):
                self._set_phase(Phase.DESCEND, step)
        elif phase is Phase.DESCEND:
            if _reached(pos, pick.grasp, 0.008) or (in_phase > 15 and self._stall >= 2):
                self._set_phase(Phase.GRASP, step)
        elif phase is Phase.GRASP:
            if in_phase >= cfg.grasp_steps:
                self._grip_gap = float(pos[2] - env.object_extents(goal.obj).low[2])
                self._slide = Slide.plan(env, goal.obj, pos)
                self._set_phase(Phase.LIFT, step)
        elif phase is Phase.LIFT:
            if self._slide is not None and (self._slide.done(pos) or (in_phase > 6 and self._stall >= 3)):
                self._slide = None  # out from under the overhang (or stuck: rise as it is)
            if self._slide is not None:
                return
            if goal.relation == "lift":
                if env.goal_done(goal) and _reached(pos, self._lift_point(pos), 0.02):
                    self._goal_index += 1
                    self._set_phase(Phase.DONE, step)
            elif pos[2] >= self._carry_height(goal) - 0.015:
                self._set_phase(Phase.TRANSPORT, step)
        elif phase is Phase.TRANSPORT:
            above = self._release_point(goal)
            if np.linalg.norm(pos[:2] - above[:2]) < 0.012:
                self._set_phase(Phase.LOWER, step)
        elif phase is Phase.LOWER:
            if _reached(pos, self._release_point(goal), 0.01) or (in_phase > 10 and self._stall >= 2):
                self._set_phase(Phase.RELEASE, step)
        elif phase is Phase.RELEASE:
            if in_phase >= cfg.release_steps:
                self._set_phase(Phase.RETREAT, step)
        elif phase is Phase.RETREAT and pos[2] >= self._retreat_height(goal) - 0.02:
            if env.goal_done(goal):
                self._goal_index += 1
            self._phase, self._pick = None, None
            self._advance(obs)

    def _carried(self, goal: Goal, pos: NDArray[np.float64]) -> bool:
        """Whether the object rises with the hand although one finger pad lost contact (a rim
        grasp that swings): off its support, at the height below the grip it was grasped at."""
        low = float(self.env.object_extents(goal.obj).low[2])
        lifted = self._pick is not None and low > self._pick.ground + 0.02
        return lifted and abs(float(pos[2]) - low - self._grip_gap) < 0.04

    def _rot_ok(self, tolerance: float) -> bool:
        if self._pick is None:
            return True
        return float(np.linalg.norm(rotation_error(self._pick.rotation, self.env.grip_rotation))) < tolerance

    # -- the plan left, in the world ------------------------------------------------------------

    def _plan_pick(self, goal: Goal) -> PickPlan:
        return self._place.plan_pick(goal)

    def _holding(self) -> bool:
        return self._phase in HOLDING

    def _carry_height(self, goal: Goal) -> float:
        return self._place.carry_height(goal, self._pick, self._holding())

    def _release_point(self, goal: Goal) -> NDArray[np.float64]:
        return self._place.release_point(goal, self._pick, self._holding())

    def _retreat_height(self, goal: Goal) -> float:
        return self._place.retreat_height(goal, self._pick, self._holding())

    def _lift_point(self, pos: NDArray[np.float64]) -> NDArray[np.float64]:
        return self._place.lift_point(pos, self._pick)

    def _subtasks_left(self) -> list[tuple[str, NDArray[np.float64]]]:
        """Each goal left as its subtasks: a description and the world point where it ends."""
        subtasks: list[tuple[str, NDArray[np.float64]]] = []
        phase = self._phase
        for index in range(self._goal_index, len(self._goals)):
            goal = self._goals[index]
            current = index == self._goal_index and phase is not None
            pick = self._pick if current and self._pick is not None else self._plan_pick(goal)
            grasped = current and phase in (HOLDING | {Phase.RELEASE, Phase.RETREAT})
            placed = current and phase in (Phase.RELEASE, Phase.RETREAT)
            if not grasped:
                subtasks.append((f"pick up the {describe(goal.obj)}", pick.grasp))
            if goal.relation == "lift":
                if not (current and phase is Phase.DONE):
                    subtasks.append(("lift it up", pick.grasp + np.array([0.0, 0.0, 0.15])))
                continue
            if not placed:
                word = "in" if goal.relation == "in" else "on"
                release = self._release_point(goal) if current else self._place.future_release(goal, pick)
                subtasks.append((f"place it {word} the {describe(goal.target or '')}", release))
        return subtasks

    def _waypoints(self, pos: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        """The hand's path from ``pos`` to the end of the next subtask (world points)."""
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
        exit_point = None if phase is not Phase.LIFT or self._slide is None else self._slide.end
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

    def _grid(self, point: NDArray[np.float64]) -> Point:
        return self.env.project(np.asarray(point, dtype=np.float64)).clamped_grid()

    # -- commands ---------------------------------------------------------------------------------

    def _command(self, obs: Observation) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        pos = obs.eef_pos
        phase, pick = self._phase, self._pick
        goal = self._goals[min(self._goal_index, len(self._goals) - 1)]
        if phase is Phase.REWIND:
            return rewind_target(pos, self._init_pos), self._place.init_rot, -1.0
        if phase is Phase.DONE or pick is None:
            return pos.copy(), self.env.grip_rotation, -1.0 if goal.relation != "lift" else 1.0
        if phase is Phase.APPROACH:
            target = pick.pregrasp
            if np.linalg.norm(pos[:2] - target[:2]) > 0.03:
                if pos[2] < target[2] - 0.02:
                    target = np.array([pos[0], pos[1], target[2]])  # rise before travelling
                else:  # travel level, then come down: a diagonal path clips tall neighbours
                    target = np.array([target[0], target[1], pos[2]])
            return target, pick.rotation, -1.0
        if phase is Phase.DESCEND:
            return pick.grasp, pick.rotation, -1.0
        if phase is Phase.GRASP:
            return pick.grasp, pick.rotation, 1.0
        if phase is Phase.LIFT:
            if self._slide is not None:
                return self._slide.command(), pick.rotation, 1.0
            if goal.relation == "lift":
                return self._lift_point(pos), pick.rotation, 1.0
            return np.array([pos[0], pos[1], self._carry_height(goal)]), pick.rotation, 1.0
        if phase is Phase.TRANSPORT:
            release = self._release_point(goal)
            return np.array([release[0], release[1], self._carry_height(goal)]), pick.rotation, 1.0
        if phase is Phase.LOWER:
            return self._release_point(goal), pick.rotation, 1.0
        if phase is Phase.RELEASE:
            return pos.copy(), pick.rotation, -1.0
        return np.array([pos[0], pos[1], self._retreat_height(goal) + 0.01]), pick.rotation, -1.0

    def _rollout(
        self,
        pos: NDArray[np.float64],
        target: NDArray[np.float64],
        rotation: NDArray[np.float64],
        grip: float,
    ) -> NDArray[np.float64]:
        turn = rotation_error(rotation, self.env.grip_rotation)
        return track_pose(pos, target, turn, grip, self.config, self.config.chunk_size)


def rewind_target(pos: NDArray[np.float64], start: NDArray[np.float64]) -> NDArray[np.float64]:
    """Where a rewind from ``pos`` heads next: ``start``, or, from more than 3 cm below it and 3 cm
    away, straight up to its height first (a diagonal path back sweeps the objects)."""
    if pos[2] < start[2] - 0.03 and np.linalg.norm(pos[:2] - start[:2]) > 0.03:
        return np.array([pos[0], pos[1], start[2]])
    return np.array(start, dtype=np.float64)


def track_pose(
    pos: NDArray[np.float64],
    target: NDArray[np.float64],
    rot_err: NDArray[np.float64],
    grip: float,
    config: ExpertConfig,
    steps: int,
) -> NDArray[np.float64]:
    """``steps`` OSC_POSE actions that drive the grip site from ``pos`` towards ``target`` and turn
    it by the world-frame axis-angle ``rot_err``, gripper command ``grip``: proportional steps
    (``config.gain``, ``config.rot_gain``) on the error the controller is predicted to leave
    (``config.tracking``), clipped to the action range; shape ``(steps, 7)``."""
    pred = pos.astype(np.float64).copy()
    rot_err = np.asarray(rot_err, dtype=np.float64).copy()
    rows = []
    for _ in range(steps):
        move = np.clip(config.gain * (target - pred), -1.0, 1.0)
        turn = np.clip(config.rot_gain * rot_err, -1.0, 1.0)
        pred = pred + move * _POS_SCALE * config.tracking
        rot_err = rot_err - turn * _ROT_SCALE * config.tracking
        rows.append(np.round(np.concatenate([move, turn, [grip]]), 4) + 0.0)  # no "-0.0"
    return np.stack(rows)


def _reached(pos: NDArray[np.float64], target: NDArray[np.float64], tolerance: float) -> bool:
    return float(np.linalg.norm(pos - target)) < tolerance
