"""Why an episode failed, read from the simulator: was the object ever held, lifted, kept.

The model's plan says what the policy *believes* (count 1: "I hold it"); the simulator says what
happened. :class:`GraspTracker` is a runner step hook that follows the first goal's object (the
one to pick) through an episode: whether both finger pads hold it (robosuite's grasp check, the
one the ``drop`` faults use) and how high it is above its height at the reset.
:func:`failure_mode` names the outcome:

=========================  ===================================================================
mode                       meaning
=========================  ===================================================================
``success``                the task's own success check held
``never grasped``          the fingers never held the object
``grasped, not lifted``    held at some step, never raised more than ``lift_m`` above its start
``lifted, then lost``      raised above ``lift_m``, no longer held at the last step
``held to the end``        raised above ``lift_m`` and still held at the last step (carried,
                           not placed within the step limit)
=========================  ===================================================================

Example:
    >>> failure_mode(GraspTrace("milk_1", None, 0, 0.0, False), success=False)
    'never grasped'
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

__all__ = ["FAILURE_MODES", "LIFT_M", "GraspTrace", "GraspTracker", "failure_mode"]

FAILURE_MODES: Final = (
    "success",
    "never grasped",
    "grasped, not lifted",
    "lifted, then lost",
    "held to the end",
)
LIFT_M: Final = 0.015
"""Height above its reset height (metres) from which an object counts as lifted."""


@dataclass(frozen=True, slots=True)
class GraspTrace:
    """What happened to the object to pick during one episode.

    Attributes:
        obj: the object followed (``None``: the task has no goal object).
        first_grasp: the first control step (1-based) at which the fingers held it.
        grasp_steps: the number of steps at which they held it.
        max_lift: its greatest height above the reset height, in metres.
        held_at_end: whether the fingers held it at the last step.
    """

    obj: str | None
    first_grasp: int | None
    grasp_steps: int
    max_lift: float
    held_at_end: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (``max_lift`` rounded to the millimetre)."""
        return {
            "obj": self.obj,
            "first_grasp": self.first_grasp,
            "grasp_steps": self.grasp_steps,
            "max_lift": round(self.max_lift, 3),
            "held_at_end": self.held_at_end,
        }


class GraspTracker:
    """A runner hook (``run_episode(..., hooks=[tracker])``) filling a :class:`GraspTrace`.

    The env needs ``goals``, ``is_grasping(name)`` and ``object_pose(name).pos`` (the harness's
    :class:`~spr_reference.sim.SimEnv` has them). A reset (``action is None``) starts afresh.
    """

    def __init__(self) -> None:
        self._start(None, 0.0)

    def _start(self, obj: str | None, z0: float) -> None:
        self._obj, self._z0 = obj, z0
        self._step = 0
        self._first: int | None = None
        self._held_steps = 0
        self._max_lift = 0.0
        self._held = False

    def __call__(self, env: Any, observation: Any, action: Any) -> None:
        if action is None:
            obj = env.goals[0].obj if env.goals else None
            self._start(obj, 0.0 if obj is None else float(env.object_pose(obj).pos[2]))
            return
        self._step += 1
        if self._obj is None:
            return
        self._held = bool(env.is_grasping(self._obj))
        if self._held:
            self._held_steps += 1
            if self._first is None:
                self._first = self._step
        self._max_lift = max(self._max_lift, float(env.object_pose(self._obj).pos[2]) - self._z0)

    def trace(self) -> GraspTrace:
        """The episode so far."""
        return GraspTrace(self._obj, self._first, self._held_steps, self._max_lift, self._held)


def failure_mode(trace: GraspTrace, *, success: bool, lift_m: float = LIFT_M) -> str:
    """The episode's mode, one of :data:`FAILURE_MODES` (see the module's table)."""
    if success:
        return "success"
    if trace.first_grasp is None:
        return "never grasped"
    if trace.max_lift <= lift_m:
        return "grasped, not lifted"
    return "held to the end" if trace.held_at_end else "lifted, then lost"
