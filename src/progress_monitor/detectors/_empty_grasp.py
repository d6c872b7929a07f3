"""Empty grasp: the gripper has stayed closed on nothing, whatever the plan says."""

from __future__ import annotations

import math
from typing import ClassVar, Literal

from pydantic import Field

from progress_monitor._errors import ConfigError
from progress_monitor._plan import MAX_OPENING, Plan
from progress_monitor.detectors._base import Anomaly, MissingPolicy
from progress_monitor.detectors._spec import Axis, DetectorConfig
from progress_monitor.detectors._window import WindowDetector

__all__ = ["EmptyGrasp", "EmptyGraspConfig"]


def _closed(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError("closed", value, f"must be a number of metres in (0, {MAX_OPENING}]")
    if not 0 < value <= MAX_OPENING:
        raise ConfigError("closed", value, f"must be in (0, {MAX_OPENING}] metres")
    return float(value)


class EmptyGrasp(WindowDetector[float]):
    """Fires when the gripper has been closed on nothing for ``window`` queries in a row.

    The input is :attr:`Plan.gripper_opening`, the robot's measured distance between the fingers
    (metres), which the caller attaches to each plan; a plan without it is a query without a
    reading (``on_missing``). Fingers that hold an object stay at least its width apart; fingers
    closed on air come together. So with a full window it fires when every opening is below
    ``closed``: ``max(window) < closed``. It sees the grasp a policy believes it made and did not
    (the count says "picked" while the hand is empty), which no count rule can.

    ``closed`` sits between the fingers pressed together (a Panda reads about 2 mm) and the
    thinnest object the robot grasps (LIBERO-Object's: 2.9 cm); ``window`` is what calibration
    chooses, from how long successful rollouts keep an empty hand closed (a missed grasp the
    policy notices and retries).

    Args:
        window: queries in a row the gripper must be closed on nothing (>= 1).
        closed: the opening in metres below which the fingers hold nothing, in ``(0, 1]``.
        on_missing: what a query without an opening does (see :data:`MissingPolicy`).
        enabled: a disabled detector records nothing and never fires.
        name: the name reported in anomalies.

    Example:
        >>> det = EmptyGrasp(window=2, closed=0.01)
        >>> [det.update(i, Plan(count=1, gripper_opening=w)) is not None
        ...  for i, w in enumerate([0.08, 0.04, 0.002, 0.04, 0.002, 0.002])]
        [False, False, False, False, False, True]
    """

    __slots__ = ("closed",)

    def __init__(
        self,
        window: int = 3,
        *,
        closed: float = 0.01,
        on_missing: MissingPolicy = "skip",
        enabled: bool = True,
        name: str = "empty_grasp",
    ) -> None:
        super().__init__(window, on_missing=on_missing, enabled=enabled, name=name, minimum=1)
        self.closed = _closed(closed)

    def read(self, plan: Plan) -> float | None:
        """The plan's gripper opening."""
        return plan.gripper_opening

    def judge(self, step: int) -> Anomaly | None:
        """Every opening of a full window below ``closed``."""
        history = self._history
        if not history.full:
            return None
        values = history.values
        if max(values) >= self.closed:
            return None
        shown = ", ".join(f"{1000 * v:.1f}" for v in values)
        limit = f"{1000 * self.closed:g}"
        return Anomaly(
            self.name,
            step,
            f"gripper closed on nothing: last {self.window} openings [{shown}] mm all < {limit} mm",
        )

    def decode(self, data: object) -> float:
        """A saved opening."""
        return float(data)  # type: ignore[arg-type]

    def __repr__(self) -> str:
        return (
            f"EmptyGrasp(window={self.window}, closed={self.closed}, on_missing={self.on_missing!r}, "
            f"enabled={self.enabled}, name={self.name!r})"
        )


class EmptyGraspConfig(DetectorConfig):
    """Settings of :class:`EmptyGrasp`.

    Example:
        >>> EmptyGraspConfig(window=4).build().window
        4
    """

    type: Literal["empty_grasp"] = "empty_grasp"
    window: int = Field(3, ge=1, le=1000, description="queries in a row closed on nothing")
    closed: float = Field(0.01, gt=0, le=MAX_OPENING, description="opening (m) below which the hand is empty")
    on_missing: MissingPolicy = "skip"

    label: ClassVar[str] = "grasp"
    calibration: ClassVar[dict[str, Axis]] = {
        "window": Axis((1, 2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 24, 32, 48), "high"),
    }

    def build(self) -> EmptyGrasp:
        """The detector."""
        return EmptyGrasp(
            self.window,
            closed=self.closed,
            on_missing=self.on_missing,
            enabled=self.enabled,
            name=self.detector_name,
        )
