"""Debounced count regression: the count-regression rule on a running median of the count."""

from __future__ import annotations

from collections import deque
from statistics import median_low
from typing import Any, ClassVar, Literal

from pydantic import Field

from progress_monitor._errors import StateError
from progress_monitor.detectors._base import MissingPolicy, check_int
from progress_monitor.detectors._count_regression import CountRegression, CountRuleConfig
from progress_monitor.detectors._spec import Axis

__all__ = ["DebouncedCountRegression", "DebouncedCountRegressionConfig"]


class DebouncedCountRegression(CountRegression):
    """:class:`CountRegression` judged on the running median of the last ``smooth`` counts.

    Each count read is first replaced by the (low) median of the last ``smooth`` raw counts,
    itself included; the count-regression rule (``window``, ``confirm``, ``rise``, ``drop``) then
    runs on those medians. A count that flickers between two values for less than half of
    ``smooth`` queries never reaches the medians, so a 1 <-> 2 flicker around a grasp does not fire,
    while a count that rises and stays fires ``smooth - (smooth - 1) // 2 - 1`` queries later than
    the plain rule. ``smooth=1`` is exactly :class:`CountRegression`.

    Args:
        window: medians kept (>= ``confirm + 1``).
        smooth: raw counts the median is taken over (>= 1; odd values are symmetric).
        confirm: recent medians that must all show the change.
        rise: the increase that counts as a regression.
        drop: the decrease that also fires, or ``None``.
        on_missing: what a query without a count does; ``"reset"`` clears the raw counts too.
        enabled: a disabled detector records nothing and never fires.
        name: the name reported in anomalies.

    Example:
        >>> from progress_monitor import Plan
        >>> det = DebouncedCountRegression(window=4, smooth=3)
        >>> flicker = [1, 1, 2, 1, 2, 1, 1, 2, 1]
        >>> any(det.update(i, Plan(count=c)) for i, c in enumerate(flicker))
        False
        >>> det.reset()
        >>> [det.update(i, Plan(count=c)) is not None for i, c in enumerate([1, 1, 2, 2, 2])]
        [False, False, False, False, True]
    """

    __slots__ = ("_raw", "smooth")

    def __init__(
        self,
        window: int = 6,
        *,
        smooth: int = 3,
        confirm: int = 2,
        rise: int = 1,
        drop: int | None = None,
        on_missing: MissingPolicy = "skip",
        enabled: bool = True,
        name: str = "debounced_count_regression",
    ) -> None:
        self.smooth = check_int("smooth", smooth, 1)
        self._raw: deque[int] = deque(maxlen=smooth)
        super().__init__(
            window, confirm=confirm, rise=rise, drop=drop, on_missing=on_missing, enabled=enabled, name=name
        )

    def record(self, step: int, value: int) -> None:
        """Add the raw count, record the running median."""
        self._raw.append(value)
        super().record(step, median_low(self._raw))

    def reset(self) -> None:
        """Forget the medians and the raw counts."""
        super().reset()
        self._raw.clear()

    def state_dict(self) -> dict[str, Any]:
        """The medians and the raw counts, as plain data."""
        return {**super().state_dict(), "raw": list(self._raw)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output."""
        try:
            raw = [int(v) for v in state["raw"]]
        except (KeyError, TypeError, ValueError) as err:
            raise StateError(f"{self.name}: bad saved state: {err!r}") from None
        super().load_state_dict(state)
        self._raw.clear()
        self._raw.extend(raw[-self.smooth :])

    def __repr__(self) -> str:
        return (
            f"DebouncedCountRegression(window={self.window}, smooth={self.smooth}, confirm={self.confirm}, "
            f"rise={self.rise}, drop={self.drop}, on_missing={self.on_missing!r}, enabled={self.enabled}, "
            f"name={self.name!r})"
        )


class DebouncedCountRegressionConfig(CountRuleConfig):
    """Settings of :class:`DebouncedCountRegression`.

    Example:
        >>> DebouncedCountRegressionConfig(smooth=5).build().smooth
        5
    """

    type: Literal["debounced_count_regression"] = "debounced_count_regression"
    window: int = Field(6, ge=2, le=1000, description="medians kept")
    smooth: int = Field(3, ge=1, le=100, description="raw counts the running median is taken over")

    label: ClassVar[str] = "debounced_count"
    calibration: ClassVar[dict[str, Axis]] = {
        "window": Axis((4, 5, 6, 8, 10), "high"),
        "smooth": Axis((3, 5), "split"),
        "confirm": Axis((2,), "split"),
    }

    def build(self) -> DebouncedCountRegression:
        """The detector."""
        return DebouncedCountRegression(self.window, smooth=self.smooth, **self.rule())

    def regression_latency(self) -> tuple[int, int]:
        """After ``window + smooth`` equal counts, a rise that stays fires once the medians show it
        for ``confirm`` queries."""
        return self.window + self.smooth, self.smooth - (self.smooth - 1) // 2 - 1 + self.confirm
