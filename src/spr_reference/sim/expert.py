"""The scripted SPR expert: a privileged-state waypoint state machine that also says what a
perfect See-Plan-Rewind model would say.

Per goal (pick ``obj``, put it in/on ``target``) the phases are approach, descend, grasp, lift,
transport, lower, release, retreat. The machine is reactive: it re-plans the pick when the
object is not held where it should be (a failed grasp, a drop, a knocked object), so faults
show up as count regressions in its answers, exactly as a trained model's would.

Inside a container whose opening lies under an overhang (a bowl in a drawer half under the
cabinet's top) the lift starts with a slide just above the floor along the opening until the
object is clear (:class:`~spr_reference.sim.clearance.Slide`), and the rim side is chosen so that
the open fingers miss the container's walls. Where to grasp is :mod:`spr_reference.sim.grasp`;
what the expert says, :mod:`spr_reference.sim.answer`.

It obeys its instruction: the task instruction, or :data:`REWIND_INSTRUCTION`, on which it opens
the gripper and moves back towards the end-effector pose it had at :meth:`ScriptedExpert.reset`
(the behaviour SPR learns from reversed demonstrations). When the task instruction returns it
re-plans from the world state.

Example:
    >>> env = make_env("lift")  # doctest: +SKIP
    >>> expert = ScriptedExpert(env)  # doctest: +SKIP
    >>> obs = env.reset(0); expert.reset()  # doctest: +SKIP
    >>> out = expert(obs, env.instruction)  # doctest: +SKIP
    >>> out.answer.count, out.actions.shape  # doctest: +SKIP
    (2, (8, 7))
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from progress_monitor import Plan
from spr_reference.sim.answer import SprAnswers, describe
from spr_reference.sim.clearance import Slide
from spr_reference.sim.geometry import rotation_error
from spr_reference.sim.grasp import TILTED, PickPlan, plan_pick, quat_matrix
from spr_reference.sim.phases import HOLDING, Phase

if TYPE_CHECKING:
    from spr_reference.sim.env import Goal, Observation, SimEnv

__all__ = ["REWIND_INSTRUCTION", "ExpertConfig", "Phase", "PolicyOutput", "ScriptedExpert", "describe"]

REWIND_INSTRUCTION: Final = "return to initial position"
"""The instruction a rewind substitutes for the task instruction."""

_POS_SCALE: Final = 0.05  # OSC_POSE: metres per unit of translation action
_ROT_SCALE: Final = 0.5  # OSC_POSE: radians per unit of rotation action
_REPLAN_SHIFT: Final = 0.03  # an object displaced this far before the grasp is picked anew
_TALL_FRACTION: Final = 0.75  # objects taller than this share of a container's depth go in lowered
_FLOOR_MARGIN: Final = 0.03  # release height of a lowered object's bottom above the container's bottom
_REPLAN_TURN: Final = 0.25  # radians an object turns before the grasp (settling, tipping) to be picked anew
_REPLAN_DROP: Final = 0.02  # metres an object falls or rises before the grasp to be picked anew


class ExpertConfig(BaseModel):
    """Settings of the scripted expert (frozen; JSON-serialisable).

    Args:
        chunk_size: actions per answer (the runner executes the chunk, then queries again).
        gain: translation gain, action units per metre of error.
        rot_gain: rotation gain, action units per radian of error.
        tracking: fraction of a commanded delta the OSC controller achieves per step (measured
            ~0.23 on the Panda at 20 Hz); used to roll the chunk forward.
        approach_height: pre-grasp height above the grasp point, metres.
        clearance: extra carrying height above the higher of object and target, metres.
        grasp_steps: steps the gripper closes before lifting.
        release_steps: steps the gripper opens before retreating.
        trajectory_points: points of the planned 2D trajectory in each answer (at most 5 in SPR).
        answer_format: ``"plan"`` (a :class:`Plan`) or ``"text"`` (``format_plan`` output).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    chunk_size: int = Field(8, ge=1, le=64)
    gain: float = Field(15.0, gt=0)
    rot_gain: float = Field(2.0, gt=0)
    tracking: float = Field(0.23, gt=0, le=1)
    approach_height: float = Field(0.10, gt=0)
    clearance: float = Field(0.08, ge=0)
    grasp_steps: int = Field(12, ge=1)
    release_steps: int = Field(10, ge=1)
    trajectory_points: int = Field(5, ge=1, le=32)
    answer_format: str = Field("plan", pattern="^(plan|text)$")


@dataclass(frozen=True, slots=True)
class PolicyOutput:
    """What a policy returns at a query: its answer (text or :class:`Plan`) and an action chunk.

    Attributes:
        answer: the SPR answer (text a parser reads, or a plan).
        actions: the action chunk, shape ``(k, 7)``.
    """

    answer: Plan | str
    actions: NDArray[np.float64]


class ScriptedExpert(SprAnswers):
    """Privileged waypoint expert over a :class:`~spr_reference.sim.env.SimEnv`.

    Call :meth:`reset` after each ``env.reset``; then call the expert as a policy:
    ``expert(observation, instruction) -> PolicyOutput``.
    """

    def __init__(self, env: SimEnv, config: ExpertConfig | None = None) -> None:
        self.env: Final = env
        self.config: Final = config or ExpertConfig()
        self._init_pos = np.zeros(3)
        self._init_rot = np.eye(3)
        self._init_finger = np.array([0.0, 1.0, 0.0])
        self._goal_index = 0
        self._phase: Phase | None = None
        self._phase_start = 0
        self._pick: PickPlan | None = None
        self._last_pos: NDArray[np.float64] | None = None
        self._stall = 0
        self._xy_offset = np.zeros(2)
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
        self._init_rot = self.env.grip_rotation.copy()
        self._init_finger = self.env.finger_axis()
        self._goal_index = 0
        self._phase = None
        self._pick = None
        self._last_pos = None
        self._stall = 0
        self._xy_offset = np.zeros(2)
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
        plan = self._answer(observation, actions)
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

    # -- geometry of the plan ----------------------------------------------------------------------

    def _plan_pick(self, goal: Goal) -> PickPlan:
        return plan_pick(
            self.env,
            goal,
            init_rotation=self._init_rot,
            init_finger=self._init_finger,
            approach_height=self.config.approach_height,
        )

    def _hold_offset(self, goal: Goal) -> float:
        if self._pick is not None and self._phase in HOLDING:
            return float(self.env.grip_pos[2] - self.env.object_extents(goal.obj).low[2])
        pick = self._pick if self._pick is not None else self._plan_pick(goal)
        return pick.hold_offset

    def _hold_xy(self, goal: Goal) -> NDArray[np.float64]:
        """Grip-site minus object-centre offset in the plane (non-zero for rim grasps)."""
        if self._phase in HOLDING:
            # A vessel carried tilted tips upright about its low edge, ending near its base centre.
            tilted = self._pick is not None and self._pick.object_rot[2, 2] <= TILTED
            env = self.env
            centre = env.object_pose(goal.obj).pos if tilted else env.object_extents(goal.obj).center
            self._xy_offset = env.grip_pos[:2] - centre[:2]
        return self._xy_offset

    def _target_top(self, goal: Goal) -> float:
        return float(self.env.object_extents(_target(goal)).high[2])

    def _carry_height(self, goal: Goal) -> float:
        pick = self._pick if self._pick is not None else self._plan_pick(goal)
        obj_low = pick.ground
        base = max(obj_low, self._target_top(goal)) if goal.target else obj_low
        return base + self._hold_offset(goal) + self.config.clearance

    def _release_point(self, goal: Goal) -> NDArray[np.float64]:
        target = self.env.target_pos(_target(goal)).copy()
        target[:2] += self._hold_xy(goal)
        target[2] = self._release_bottom(goal) + self._hold_offset(goal)
        return target

    def _release_bottom(self, goal: Goal) -> float:
        """Height of the object's bottom at release: just above the target's top, except that a
        tall object going *in* a container is lowered to near its floor (dropped from the rim it
        tilts and lodges on the rim or stays wedged in the open fingers)."""
        top = self._target_top(goal)
        if goal.relation == "in":
            ext = self.env.object_extents(goal.obj)
            floor = float(self.env.object_extents(_target(goal)).low[2]) + _FLOOR_MARGIN
            if float(ext.high[2] - ext.low[2]) > _TALL_FRACTION * (top - floor):
                return floor
        return top + 0.015

    def _future_release(self, goal: Goal, pick: PickPlan) -> NDArray[np.float64]:
        target = self.env.target_pos(_target(goal)).copy()
        target[2] = self._release_bottom(goal) + pick.hold_offset
        return target

    def _slide_end(self) -> NDArray[np.float64] | None:
        return None if self._slide is None else self._slide.end

    def _retreat_height(self, goal: Goal) -> float:
        return float(self._release_point(goal)[2]) + 0.06

    def _lift_point(self, pos: NDArray[np.float64]) -> NDArray[np.float64]:
        pick = self._pick
        base = pick.grasp if pick is not None else pos
        return np.array([base[0], base[1], base[2] + 0.15])

    # -- commands ---------------------------------------------------------------------------------

    def _command(self, obs: Observation) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        pos = obs.eef_pos
        phase, pick = self._phase, self._pick
        goal = self._goals[min(self._goal_index, len(self._goals) - 1)]
        if phase is Phase.REWIND:
            target = self._init_pos.copy()
            if pos[2] < self._init_pos[2] - 0.03 and np.linalg.norm(pos[:2] - target[:2]) > 0.03:
                target = np.array([pos[0], pos[1], self._init_pos[2]])  # rise first, then go back
            return target, self._init_rot, -1.0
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
        cfg = self.config
        pred = pos.astype(np.float64).copy()
        rot_err = rotation_error(rotation, self.env.grip_rotation)
        rows = []
        for _ in range(cfg.chunk_size):
            move = np.clip(cfg.gain * (target - pred), -1.0, 1.0)
            turn = np.clip(cfg.rot_gain * rot_err, -1.0, 1.0)
            pred = pred + move * _POS_SCALE * cfg.tracking
            rot_err = rot_err - turn * _ROT_SCALE * cfg.tracking
            rows.append(np.round(np.concatenate([move, turn, [grip]]), 4) + 0.0)  # no "-0.0"
        return np.stack(rows)


def _target(goal: Goal) -> str:
    if goal.target is None:
        raise ValueError(f"goal {goal} has no target to place the object at")
    return goal.target


def _reached(pos: NDArray[np.float64], target: NDArray[np.float64], tolerance: float) -> bool:
    return float(np.linalg.norm(pos - target)) < tolerance
