"""The scripted SPR expert: a privileged-state waypoint state machine that also says what a
perfect See-Plan-Rewind model would say.

Per goal (pick ``obj``, put it in/on ``target``) the phases are approach, descend, grasp, lift,
transport, lower, release, retreat. The machine is reactive: it re-plans the pick when the
object is not held where it should be (a failed grasp, a drop, a knocked object), so faults
show up as count regressions in its answers, exactly as a trained model's would.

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

import enum
import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from progress_monitor import Plan, Point, Subtask
from spr_reference.sim.geometry import Extents, narrowest_axis, rot_z, rotation_error, wrap_half_turn

if TYPE_CHECKING:
    from spr_reference.sim.env import Goal, Observation, SimEnv

__all__ = ["REWIND_INSTRUCTION", "ExpertConfig", "Phase", "PolicyOutput", "ScriptedExpert", "describe"]

REWIND_INSTRUCTION: Final = "return to initial position"
"""The instruction a rewind substitutes for the task instruction."""

_POS_SCALE: Final = 0.05  # OSC_POSE: metres per unit of translation action
_ROT_SCALE: Final = 0.5  # OSC_POSE: radians per unit of rotation action
_MAX_GRASP_WIDTH: Final = 0.07  # wider objects are grasped by their rim
_REPLAN_SHIFT: Final = 0.03  # an object displaced this far before the grasp is picked anew
_RIM_INSET: Final = 0.008  # grasp point inside the outer rim edge: on the wall itself
_TALL_FRACTION: Final = 0.75  # objects taller than this share of a container's depth go in lowered
_FLOOR_MARGIN: Final = 0.03  # release height of a lowered object's bottom above the container's bottom
_TILTED: Final = math.cos(math.radians(8.0))  # a vessel whose axis leans more than this is "tilted"
_REPLAN_TURN: Final = 0.25  # radians an object turns before the grasp (settling, tipping) to be picked anew
_REPLAN_DROP: Final = 0.02  # metres an object falls or rises before the grasp to be picked anew
_RIM_OBJECTS: Final = ("bowl", "mug", "cup", "ramekin")  # open vessels: grasp the rim, not the middle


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


class Phase(str, enum.Enum):
    """Where the expert is in its current goal."""

    APPROACH = "approach"
    DESCEND = "descend"
    GRASP = "grasp"
    LIFT = "lift"
    TRANSPORT = "transport"
    LOWER = "lower"
    RELEASE = "release"
    RETREAT = "retreat"
    DONE = "done"
    REWIND = "rewind"


_HOLDING: Final = frozenset({Phase.LIFT, Phase.TRANSPORT, Phase.LOWER})


@dataclass(frozen=True, slots=True)
class PolicyOutput:
    """What a policy returns at a query: its answer (text or :class:`Plan`) and an action chunk.

    Attributes:
        answer: the SPR answer (text a parser reads, or a plan).
        actions: the action chunk, shape ``(k, 7)``.
    """

    answer: Plan | str
    actions: NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class _PickPlan:
    grasp: NDArray[np.float64]
    pregrasp: NDArray[np.float64]
    rotation: NDArray[np.float64]
    hold_offset: float  # grip height above the object's bottom once grasped
    ground: float  # the object's bottom when the pick was planned
    object_xy: NDArray[np.float64]  # the object's centre when the pick was planned
    object_rot: NDArray[np.float64]  # the object's rotation matrix when the pick was planned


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


class ScriptedExpert:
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
        self._pick: _PickPlan | None = None
        self._last_pos: NDArray[np.float64] | None = None
        self._stall = 0
        self._xy_offset = np.zeros(2)
        self._grip_gap = 0.0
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
        held = env.is_grasping(goal.obj) or (self._phase in _HOLDING and self._carried(goal, pos))
        phase = self._phase
        if phase is Phase.LOWER and not held and _reached(pos, self._release_point(goal), 0.03):
            self._set_phase(Phase.RELEASE, step)
            return
        if phase in _HOLDING and in_phase > 4 and not held:
            self._pick = self._plan_pick(goal)  # lost it: pick again from where it lies
            self._set_phase(Phase.APPROACH, step)
            return
        if phase in (Phase.APPROACH, Phase.DESCEND) and not held:
            ext = env.object_extents(goal.obj)
            moved = np.linalg.norm(ext.center[:2] - pick.object_xy)
            now = _quat_matrix(env.object_pose(goal.obj).quat)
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
                self._set_phase(Phase.LIFT, step)
        elif phase is Phase.LIFT:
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

    def _plan_pick(self, goal: Goal) -> _PickPlan:
        env = self.env
        ext = env.object_extents(goal.obj)
        axis, width = narrowest_axis(ext.corners, env.finger_axis())
        grasp = ext.center.copy()
        if width <= _MAX_GRASP_WIDTH and not any(word in goal.obj for word in _RIM_OBJECTS):
            grasp[2] = max(ext.low[2] + 0.012, min(ext.center[2], ext.high[2] - 0.02))
            grasp[:2] = self._clear_grasp_point(goal, ext, grasp, axis)
        elif (tilted := self._tilted_rim_point(goal, ext)) is not None:
            grasp, axis = tilted
        else:
            # Open vessels and wide objects: grasp the rim, fingers radial, on the side whose
            # hand footprint keeps the most clearance from taller neighbours (ties: the side
            # facing the robot base).
            grasp[:2] = self._rim_point(goal, ext, float(ext.high[2] - 0.015))
            axis = np.array([*(grasp[:2] - env.object_pose(goal.obj).pos[:2]), 0.0])
            axis /= max(float(np.linalg.norm(axis)), 1e-9)
            grasp[2] = ext.high[2] - 0.015
        init_angle = math.atan2(self._init_finger[1], self._init_finger[0])
        yaw = wrap_half_turn(math.atan2(axis[1], axis[0]) - init_angle)
        rotation = rot_z(yaw) @ self._init_rot
        pregrasp = grasp + np.array([0.0, 0.0, self.config.approach_height])
        return _PickPlan(
            grasp,
            pregrasp,
            rotation,
            float(grasp[2] - ext.low[2]),
            float(ext.low[2]),
            ext.center[:2].copy(),
            _quat_matrix(env.object_pose(goal.obj).quat),
        )

    def _tilted_rim_point(
        self, goal: Goal, ext: Extents
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """Rim grasp of a vessel lying tilted (on a support's edge): ``(grasp, closing axis)``.

        Of the rim, only the two points on the horizontal line through the rim's centre have a
        vertical wall a vertical hand can pinch; the one whose hand footprint keeps the most
        clearance is taken (ties: the robot side). ``None`` for an upright object.
        """
        if not any(word in goal.obj for word in _RIM_OBJECTS):
            return None
        pose = self.env.object_pose(goal.obj)
        rot = _quat_matrix(pose.quat)
        up = rot[:, 2]
        if up[2] > _TILTED:
            return None
        local = (ext.corners - pose.pos) @ rot
        lo, hi = local.min(axis=0), local.max(axis=0)
        centre = pose.pos + rot @ np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), hi[2]])
        radius = max(0.25 * float(hi[0] - lo[0] + hi[1] - lo[1]) - _RIM_INSET, 0.0)
        side = np.array([-up[1], up[0], 0.0])
        side /= max(float(np.linalg.norm(side)), 1e-9)
        toward = self.env.robot_base_pos - centre
        obstacles = self._obstacles(goal, ext, float(centre[2]) - 0.02)
        best: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None
        for sign in (1.0, -1.0):
            u = sign * side
            point = centre + radius * u
            footprint = point[:2] + np.outer(np.linspace(-0.09, 0.09, 7), u[:2])
            clearance = min((_box_distance(footprint, o) for o in obstacles), default=1.0)
            score = min(clearance, 0.06) + (0.001 if float(u[:2] @ toward[:2]) > 0 else 0.0)
            if best is None or score > best[0]:
                best = (score, point, u)
        assert best is not None
        grasp = best[1] - np.array([0.0, 0.0, 0.02])
        return grasp, best[2]

    def _obstacles(self, goal: Goal, ext: Extents, height: float) -> list[Extents]:
        """Other objects rising above ``height`` that do not contain the object (its support)."""
        out = []
        for name in self.env.object_names:
            if name == goal.obj:
                continue
            other = self.env.object_extents(name)
            if other.high[2] > height and not np.all(
                (other.low[:2] <= ext.low[:2]) & (other.high[:2] >= ext.high[:2])
            ):
                out.append(other)
        return out

    def _clear_grasp_point(
        self, goal: Goal, ext: Extents, grasp: NDArray[np.float64], axis: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Slide the grasp along the object's long side so the hand clears taller neighbours.

        The Panda hand is long along the closing axis (about 18 cm) and thin across it; the
        candidates keep the fingers on the object, preferring the centre on ties.
        """
        obstacles = self._obstacles(goal, ext, float(grasp[2]) + 0.02)
        if not obstacles:
            return grasp[:2]
        side = np.array([-axis[1], axis[0]])
        proj = ext.corners[:, :2] @ side
        half = 0.5 * float(proj.max() - proj.min())
        along = np.linspace(-0.09, 0.09, 7)
        best, best_score = grasp[:2], -1.0
        for frac in (0.0, -0.3, 0.3, -0.55, 0.55):
            point = grasp[:2] + side * frac * half
            footprint = np.concatenate(
                [point + np.outer(along, axis[:2]) + w * side for w in (-0.03, 0.0, 0.03)]
            )
            clearance = min(_box_distance(footprint, o) for o in obstacles)
            score = min(clearance, 0.04) - 0.01 * abs(frac)
            if score > best_score:
                best, best_score = point, score
        return best

    def _rim_point(self, goal: Goal, ext: Extents, height: float) -> NDArray[np.float64]:
        env = self.env
        centre = env.object_pose(goal.obj).pos[:2]
        toward = env.robot_base_pos[:2] - centre
        base_angle = math.atan2(toward[1], toward[0])
        obstacles = self._obstacles(goal, ext, height)
        best, best_score = centre, -1.0
        for k in range(8):
            angle = base_angle + k * math.pi / 4
            u = np.array([math.cos(angle), math.sin(angle)])
            proj = ext.corners[:, :2] @ u
            point = centre + u * max(0.5 * float(proj.max() - proj.min()) - _RIM_INSET, 0.0)
            footprint = point + np.outer(np.linspace(-0.09, 0.09, 7), u)
            clearance = min((_box_distance(footprint, o) for o in obstacles), default=1.0)
            score = min(clearance, 0.06) - 0.002 * min(k, 8 - k)  # prefer the robot side on ties
            if score > best_score:
                best, best_score = point, score
        return best

    def _hold_offset(self, goal: Goal) -> float:
        if self._pick is not None and self._phase in _HOLDING:
            return float(self.env.grip_pos[2] - self.env.object_extents(goal.obj).low[2])
        pick = self._pick if self._pick is not None else self._plan_pick(goal)
        return pick.hold_offset

    def _hold_xy(self, goal: Goal) -> NDArray[np.float64]:
        """Grip-site minus object-centre offset in the plane (non-zero for rim grasps)."""
        if self._phase in _HOLDING:
            # A vessel carried tilted tips upright about its low edge, ending near its base centre.
            tilted = self._pick is not None and self._pick.object_rot[2, 2] <= _TILTED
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

    def _retreat_height(self, goal: Goal) -> float:
        return self._release_point(goal)[2] + 0.06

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

    # -- the SPR answer ------------------------------------------------------------------------------

    def _answer(self, obs: Observation, actions: NDArray[np.float64]) -> Plan:
        subtasks: list[Subtask] = []
        waypoints: list[NDArray[np.float64]] = []
        phase = self._phase
        for index in range(self._goal_index, len(self._goals)):
            goal = self._goals[index]
            current = index == self._goal_index and phase is not None
            pick = self._pick if current and self._pick is not None else self._plan_pick(goal)
            grasped = current and phase in (_HOLDING | {Phase.RELEASE, Phase.RETREAT})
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

    def _future_release(self, goal: Goal, pick: _PickPlan) -> NDArray[np.float64]:
        target = self.env.target_pos(_target(goal)).copy()
        target[2] = self._release_bottom(goal) + pick.hold_offset
        return target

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
        if goal.relation == "lift":
            return [self._lift_point(pos)]
        release = self._release_point(goal)
        carry = self._carry_height(goal)
        if phase is Phase.LIFT:
            return [np.array([pos[0], pos[1], carry]), np.array([release[0], release[1], carry]), release]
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


def _target(goal: Goal) -> str:
    if goal.target is None:
        raise ValueError(f"goal {goal} has no target to place the object at")
    return goal.target


def _quat_matrix(quat: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix of a unit quaternion ``(w, x, y, z)``."""
    w, x, y, z = (float(v) for v in quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _box_distance(points: NDArray[np.float64], box: Extents) -> float:
    """Smallest horizontal distance from ``points`` (n, 2) to the footprint of ``box``."""
    gap = np.maximum(np.maximum(box.low[:2] - points, points - box.high[:2]), 0.0)
    return float(np.min(np.linalg.norm(gap, axis=1)))


def _reached(pos: NDArray[np.float64], target: NDArray[np.float64], tolerance: float) -> bool:
    return float(np.linalg.norm(pos - target)) < tolerance
