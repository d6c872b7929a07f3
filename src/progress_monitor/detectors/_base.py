"""The detector protocol and what a detector reports."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

from progress_monitor._errors import ConfigError
from progress_monitor._plan import Plan

__all__ = [
    "MISSING_POLICIES",
    "Anomaly",
    "Detector",
    "MissingPolicy",
    "check_int",
    "check_missing_policy",
]

MissingPolicy = Literal["skip", "reset"]
"""What a detector does with a query that has no reading (unparseable answer, absent field).

- ``"skip"``: the query is ignored; the history is untouched, so persistence carries across it.
  This is what the public SPR evaluation does with unparseable answers.
- ``"reset"``: the history is cleared; an anomaly must build up again from scratch.
"""
MISSING_POLICIES: tuple[MissingPolicy, ...] = ("skip", "reset")


def check_missing_policy(value: object, field: str = "on_missing") -> MissingPolicy:
    """Return ``value`` if it is a valid :data:`MissingPolicy`, else raise :class:`ConfigError`."""
    if value not in MISSING_POLICIES:
        raise ConfigError(field, value, f"must be one of {', '.join(MISSING_POLICIES)}")
    return value


def check_int(field: str, value: object, minimum: int) -> int:
    """Return ``value`` if it is an integer >= ``minimum``, else raise :class:`ConfigError`."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(field, value, f"must be an integer >= {minimum}")
    return value


@dataclass(frozen=True, slots=True)
class Anomaly:
    """What fired, when and why.

    Attributes:
        detector: name of the detector that fired.
        step: index of the model query at which it fired.
        reason: a human-readable explanation naming the readings involved.
    """

    detector: str
    step: int
    reason: str

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"detector": self.detector, "step": self.step, "reason": self.reason}


@runtime_checkable
class Detector(Protocol):
    """The contract every detector follows; check yours with :func:`check_detector`.

    A detector sees every recorded model query in order. It keeps whatever history it needs,
    returns an :class:`Anomaly` when its rule fires, and forgets everything on :meth:`reset`.
    ``plan`` is ``None`` when the query produced no readable answer.
    """

    @property
    def name(self) -> str:
        """A short identifier, used in :attr:`Anomaly.detector`."""
        ...

    def update(self, step: int, plan: Plan | None) -> Anomaly | None:
        """Record one query and report an anomaly if the rule fires now."""
        ...

    def reset(self) -> None:
        """Forget all history."""
        ...
