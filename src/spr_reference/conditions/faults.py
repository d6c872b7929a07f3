"""Fault injection for recovery experiments: seeded, composable, JSON-serialisable specs.

A fault fires once, at a chosen step or event, and then acts for a while:

- :class:`DropObject`: the gripper is forced open (a failed grasp with ``on="grasped"``, a drop
  during transport with ``on="lifted"``);
- :class:`KnockObject`: the object is moved to a new place on the table (out of the hand if held);
- :class:`PushArm`: an external horizontal force pushes the hand;
- :class:`BlockArm`: the arm is held in place, so its plan stalls.

Example:
    >>> spec = DropObject(trigger=Trigger(on="lifted"), duration=20)
    >>> FaultSpecAdapter.validate_json(spec.model_dump_json()) == spec
    True
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, model_validator

if TYPE_CHECKING:
    from spr_reference.sim.perturbable import PerturbationTarget

__all__ = [
    "BlockArm",
    "DropObject",
    "FaultSet",
    "FaultSpec",
    "FaultSpecAdapter",
    "KnockObject",
    "PushArm",
    "Trigger",
]


class Trigger(BaseModel):
    """When a fault fires: at control step ``at_step``, or at the first step an event holds.

    Events concern ``obj`` (default: the object of the task's first goal): ``"grasped"`` (both
    finger pads touch it), ``"lifted"`` (grasped and raised 5 cm above where it started, i.e.
    in transport). ``delay`` steps are waited after the event.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    at_step: int | None = Field(None, ge=0)
    on: Literal["grasped", "lifted"] | None = None
    obj: str | None = None
    delay: int = Field(0, ge=0)

    @model_validator(mode="after")
    def _one_condition(self) -> Trigger:
        if (self.at_step is None) == (self.on is None):
            raise ValueError(
                f"a trigger needs exactly one of at_step and on, actual values: "
                f"at_step={self.at_step}, on={self.on}"
            )
        return self


class _Fault(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    trigger: Trigger


class DropObject(_Fault):
    """Force the gripper open for ``duration`` steps once triggered."""

    kind: Literal["drop_object"] = "drop_object"
    duration: int = Field(15, ge=1)


class KnockObject(_Fault):
    """Move the object ``distance`` metres horizontally in a random direction (seeded)."""

    kind: Literal["knock_object"] = "knock_object"
    distance: float = Field(0.08, gt=0, le=0.3)


class PushArm(_Fault):
    """Push the hand with a horizontal force of ``force`` newtons for ``duration`` steps."""

    kind: Literal["push_arm"] = "push_arm"
    force: float = Field(60.0, gt=0)
    duration: int = Field(8, ge=1)


class BlockArm(_Fault):
    """Hold the arm joints where they are for ``duration`` steps (the plan stalls)."""

    kind: Literal["block_arm"] = "block_arm"
    duration: int = Field(60, ge=1)


FaultSpec = Annotated[DropObject | KnockObject | PushArm | BlockArm, Field(discriminator="kind")]
"""Any fault spec; ``FaultSpecAdapter`` reads one from JSON."""
FaultSpecAdapter: TypeAdapter[FaultSpec] = TypeAdapter(FaultSpec)


class FaultSet:
    """The faults of one episode, bound to an env and a seeded generator; used by the runner."""

    def __init__(self, specs: Sequence[FaultSpec], env: PerturbationTarget, seed: int) -> None:
        self._env = env
        self._rng = np.random.default_rng(seed)
        self._specs = tuple(specs)
        self._fired_at: list[int | None] = [None] * len(self._specs)
        self._event_at: list[int | None] = [None] * len(self._specs)
        self._held: list[NDArray[np.float64] | None] = [None] * len(self._specs)
        default_obj = env.goals[0].obj if env.goals else None
        self._objects = [s.trigger.obj or default_obj for s in self._specs]
        self._start_z = {
            obj: float(env.object_pose(obj).pos[2]) for obj in set(self._objects) if obj is not None
        }
        self._push_dirs: dict[int, NDArray[np.float64]] = {}
        self.fired_log: list[tuple[str, int]] = []

    @property
    def fired(self) -> tuple[tuple[str, int], ...]:
        """``(kind, step)`` of each fault that fired so far."""
        return tuple(self.fired_log)

    def _event(self, i: int, step: int) -> bool:
        trig = self._specs[i].trigger
        if trig.at_step is not None:
            return step >= trig.at_step
        if self._event_at[i] is None:
            obj = self._objects[i]
            if obj is None:
                return False
            grasped = self._env.is_grasping(obj)
            if trig.on == "lifted":
                grasped = grasped and self._env.object_pose(obj).pos[2] > self._start_z[obj] + 0.05
            if grasped:
                self._event_at[i] = step
        return self._event_at[i] is not None and step >= self._event_at[i] + trig.delay  # type: ignore[operator]

    def filter_action(self, action: NDArray[np.float64], step: int) -> NDArray[np.float64]:
        """Fire due faults, then return the action as the faults alter it."""
        out = np.array(action, dtype=np.float64)
        for i, spec in enumerate(self._specs):
            if self._fired_at[i] is None and self._event(i, step):
                self._fired_at[i] = step
                self.fired_log.append((spec.kind, step))
                self._fire(i, spec)
            start = self._fired_at[i]
            if start is None:
                continue
            if isinstance(spec, DropObject) and step < start + spec.duration:
                out[6] = -1.0
            if isinstance(spec, PushArm):
                self._push(i, spec, active=step < start + spec.duration)
        return out

    def after_step(self, step: int) -> bool:
        """Apply the faults that act on the state after a physics step (blocking).

        Returns:
            whether the state was changed (the caller must observe again).
        """
        changed = False
        for i, spec in enumerate(self._specs):
            start, held = self._fired_at[i], self._held[i]
            if isinstance(spec, BlockArm) and start is not None and held is not None:
                if step <= start + spec.duration:
                    self._env.set_arm_joints(held, reset_controller=False)
                    changed = True
                else:
                    self._held[i] = None
        return changed

    def _fire(self, i: int, spec: FaultSpec) -> None:
        env = self._env
        if isinstance(spec, KnockObject):
            obj = self._objects[i]
            if obj is None:
                return
            angle = self._rng.uniform(0, 2 * np.pi)
            offset = spec.distance * np.array([np.cos(angle), np.sin(angle)])
            env.move_object(obj, offset)
        elif isinstance(spec, BlockArm):
            self._held[i] = env.arm_joints()
        elif isinstance(spec, PushArm):
            angle = self._rng.uniform(0, 2 * np.pi)
            self._push_dirs[i] = np.array([np.cos(angle), np.sin(angle), 0.0])

    def _push(self, i: int, spec: PushArm, *, active: bool) -> None:
        force = spec.force * self._push_dirs[i] if active else np.zeros(3)
        self._env.push_hand(force)
