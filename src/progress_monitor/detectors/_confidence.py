"""Count confidence: the policy's own probability of the count it wrote staying low, or falling."""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

from pydantic import Field, model_validator

from progress_monitor._errors import ConfigError, StateError
from progress_monitor._plan import Plan
from progress_monitor.detectors._base import Anomaly, MissingPolicy
from progress_monitor.detectors._spec import Axis, DetectorConfig
from progress_monitor.detectors._window import WindowDetector

__all__ = ["CountConfidence", "CountConfidenceConfig"]


def _probability(field: str, value: object, *, strict_zero: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(field, value, "must be a number in (0, 1]")
    if not (0 < value <= 1 if strict_zero else 0 <= value <= 1):
        raise ConfigError(field, value, "must be in (0, 1]" if strict_zero else "must be in [0, 1]")
    return float(value)


class CountConfidence(WindowDetector[float]):
    """Fires when the policy's confidence in its remaining-subtask count stays low, or falls.

    The input is :attr:`Plan.count_confidence`: the probability the policy gave the count it wrote
    (the softmax probability of the count token; ``exp`` of its log-probability for a served
    model). A plan without it is a query without a reading (``on_missing``). The last ``window``
    confidences are kept; with a full window it fires

    - **low** when every one is below ``threshold``: ``max(window) < threshold``;
    - **falling** (when ``drop`` is set) when every one is at least ``drop`` below the highest
      confidence read since the last reset: ``max(window) <= peak - drop``.

    Args:
        window: confidences that must all be low (>= 1).
        threshold: the low level in (0, 1], or ``None`` for no low trigger.
        drop: the fall in (0, 1] from the peak, or ``None`` for no falling trigger.
        on_missing: what a query without a confidence does (see :data:`MissingPolicy`).
        enabled: a disabled detector records nothing and never fires.
        name: the name reported in anomalies.

    Example:
        >>> det = CountConfidence(window=2, threshold=0.5)
        >>> [det.update(i, Plan(count=1, count_confidence=p)) is not None
        ...  for i, p in enumerate([0.9, 0.4, 0.8, 0.3, 0.2])]
        [False, False, False, False, True]
    """

    __slots__ = ("_peak", "drop", "threshold")

    def __init__(
        self,
        window: int = 3,
        *,
        threshold: float | None = 0.5,
        drop: float | None = None,
        on_missing: MissingPolicy = "skip",
        enabled: bool = True,
        name: str = "count_confidence",
    ) -> None:
        super().__init__(window, on_missing=on_missing, enabled=enabled, name=name, minimum=1)
        self.threshold = None if threshold is None else _probability("threshold", threshold, strict_zero=True)
        self.drop = None if drop is None else _probability("drop", drop, strict_zero=True)
        if self.threshold is None and self.drop is None:
            raise ConfigError("threshold", threshold, "set threshold or drop (or both)")
        self._peak: float | None = None

    def read(self, plan: Plan) -> float | None:
        """The plan's count confidence."""
        return plan.count_confidence

    def record(self, step: int, value: float) -> None:
        """Record a confidence and keep the peak."""
        self._peak = value if self._peak is None else max(self._peak, value)
        super().record(step, value)

    def reset(self) -> None:
        """Forget the confidences and the peak."""
        super().reset()
        self._peak = None

    def judge(self, step: int) -> Anomaly | None:
        """Low or falling over a full window (see the class docs)."""
        history = self._history
        if not history.full:
            return None
        values = history.values
        top = max(values)
        shown = ", ".join(f"{v:.3f}" for v in values)
        if self.threshold is not None and top < self.threshold:
            return Anomaly(
                self.name,
                step,
                f"count confidence low: last {self.window} [{shown}] all < {self.threshold:g}",
            )
        peak = self._peak
        if self.drop is not None and peak is not None and top <= peak - self.drop:
            return Anomaly(
                self.name,
                step,
                f"count confidence fell: last {self.window} [{shown}] all <= peak {peak:.3f} - {self.drop:g}",
            )
        return None

    def state_dict(self) -> dict[str, Any]:
        """The confidences and the peak, as plain data."""
        return {**super().state_dict(), "peak": self._peak}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output."""
        try:
            peak = None if state["peak"] is None else float(state["peak"])
        except (KeyError, TypeError, ValueError) as err:
            raise StateError(f"{self.name}: bad saved state: {err!r}") from None
        super().load_state_dict(state)
        self._peak = peak

    def decode(self, data: Any) -> float:
        """A saved confidence."""
        return float(data)

    def __repr__(self) -> str:
        return (
            f"CountConfidence(window={self.window}, threshold={self.threshold}, drop={self.drop}, "
            f"on_missing={self.on_missing!r}, enabled={self.enabled}, name={self.name!r})"
        )


class CountConfidenceConfig(DetectorConfig):
    """Settings of :class:`CountConfidence`.

    Example:
        >>> CountConfidenceConfig(threshold=0.3).build().threshold
        0.3
    """

    type: Literal["count_confidence"] = "count_confidence"
    window: int = Field(3, ge=1, le=1000, description="confidences that must all be low")
    threshold: float | None = Field(0.5, gt=0, le=1, description="low level; None: no low trigger")
    drop: float | None = Field(None, gt=0, le=1, description="fall from the peak; None: no falling trigger")
    on_missing: MissingPolicy = "skip"

    label: ClassVar[str] = "confidence"
    calibration: ClassVar[dict[str, Axis]] = {
        "threshold": Axis((0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8), "low"),
        "window": Axis((1, 2, 3, 4, 6, 8), "high"),
    }

    @model_validator(mode="after")
    def _a_trigger(self) -> CountConfidenceConfig:
        if self.threshold is None and self.drop is None:
            raise ValueError("set threshold or drop (or both)")
        return self

    def build(self) -> CountConfidence:
        """The detector."""
        return CountConfidence(
            self.window,
            threshold=self.threshold,
            drop=self.drop,
            on_missing=self.on_missing,
            enabled=self.enabled,
            name=self.detector_name,
        )
