"""Named faults: the specs behind the short names that the eval suites and ``spr collect`` share.

==================  ===========================================================================
name                spec (:mod:`spr_reference.conditions.faults`)
==================  ===========================================================================
``drop``            ``DropObject(Trigger(on="grasped", delay=3), duration=25)``: the gripper is
                    forced open 3 steps after both finger pads touch the object, before it is
                    lifted (a failed grasp: the object stays where it was)
``drop-lifted``     ``DropObject(Trigger(on="lifted"), duration=15)``: forced open once the
                    object is held 5 cm above its start (dropped in transport, it falls back)
``knock``           ``KnockObject(Trigger(at_step=10), distance=0.05)``: moved 5 cm in a seeded
                    direction at step 10 (before the grasp)
``push``            ``PushArm(Trigger(at_step=20))``: a 60 N horizontal push for 8 steps
``block``           ``BlockArm(Trigger(at_step=16), duration=30)``: the arm held for 30 steps
==================  ===========================================================================

The ``faults`` suite cycles ``drop, knock, push, block`` by episode and ``drop`` runs ``drop`` only
(:mod:`spr_reference.eval.suites`); ``drop-lifted`` is used by no suite (recorded results stay as
they were). :class:`FaultSchedule` says which episodes of a collection get which fault.

Example:
    >>> named_fault("knock").distance
    0.05
    >>> [FaultSchedule(("drop", "knock"), every=2).kind_for(n) for n in range(6)]
    ['drop', None, 'knock', None, 'drop', None]
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final

from spr_reference.conditions.faults import BlockArm, DropObject, FaultSpec, KnockObject, PushArm, Trigger

__all__ = ["FAULT_KINDS", "FaultSchedule", "named_fault"]

_SPECS: Final[dict[str, Callable[[], FaultSpec]]] = {
    "drop": lambda: DropObject(trigger=Trigger(on="grasped", delay=3), duration=25),
    "drop-lifted": lambda: DropObject(trigger=Trigger(on="lifted"), duration=15),
    "knock": lambda: KnockObject(trigger=Trigger(at_step=10), distance=0.05),
    "push": lambda: PushArm(trigger=Trigger(at_step=20)),
    "block": lambda: BlockArm(trigger=Trigger(at_step=16), duration=30),
}
FAULT_KINDS: Final = tuple(_SPECS)
"""The fault names, in table order."""


def _unknown(kind: str) -> str:
    return f"unknown fault kind {kind!r}; valid kinds: {', '.join(FAULT_KINDS)}"


def named_fault(kind: str) -> FaultSpec:
    """The spec of fault ``kind`` (a fresh, frozen value).

    Raises:
        ValueError: ``kind`` is not one of :data:`FAULT_KINDS` (the message lists them).
    """
    if kind not in _SPECS:
        raise ValueError(_unknown(kind))
    return _SPECS[kind]()


@dataclass(frozen=True, slots=True)
class FaultSchedule:
    """Which episodes of a collection get a fault, and which one.

    Episode number ``n`` (counted from the first seed or state of the collection) gets a fault
    when ``n % every == 0``; the faulted episodes take the kinds in turn:
    ``kinds[(n // every) % len(kinds)]``. A kind listed twice comes twice as often.

    Args:
        kinds: fault names (:data:`FAULT_KINDS`), at least one.
        every: the period, >= 1 (1: every episode).

    Raises:
        ValueError: no kinds, an unknown kind or ``every < 1``.
    """

    kinds: tuple[str, ...]
    every: int = 1

    def __post_init__(self) -> None:
        if not self.kinds:
            raise ValueError("a fault schedule needs at least one kind")
        for kind in self.kinds:
            if kind not in _SPECS:
                raise ValueError(_unknown(kind))
        if self.every < 1:
            raise ValueError(f"every must be >= 1, actual value: {self.every}")

    @classmethod
    def parse(cls, kinds: str, every: int = 1) -> FaultSchedule:
        """A schedule from a comma list (``"drop,knock"``; spaces around names are ignored).

        Raises:
            ValueError: an empty name in the list, an unknown kind or ``every < 1``.
        """
        names = tuple(name.strip() for name in kinds.split(","))
        if not all(names):
            raise ValueError("empty fault kind (separate kinds by single commas, e.g. drop,knock)")
        return cls(names, every)

    def kind_for(self, episode: int) -> str | None:
        """The fault name of episode number ``episode``, or ``None`` for a fault-free episode."""
        if episode % self.every:
            return None
        return self.kinds[(episode // self.every) % len(self.kinds)]

    def settings(self) -> dict[str, Any]:
        """JSON-ready settings (recorded in a demo file's ``env_args``)."""
        return {"kinds": list(self.kinds), "every": self.every}
