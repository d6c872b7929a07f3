"""Time budget: the baseline that fires once an episode has run a fixed number of queries."""

from __future__ import annotations

from typing import Any, ClassVar, Literal

from pydantic import Field

from progress_monitor._errors import StateError
from progress_monitor._plan import Plan
from progress_monitor.detectors._base import Anomaly, check_int
from progress_monitor.detectors._spec import Axis, DetectorConfig

__all__ = ["TimeBudget", "TimeBudgetConfig"]


class TimeBudget:
    """Fires at every query after the first ``queries`` since the last reset, whatever the answers.

    It reads nothing from the plans: it is the "fire at step T" baseline that detection benchmarks
    compare the progress detectors with (with a chunk of ``k`` actions per query, step ``T`` is
    query ``T / k``). Queries without a readable answer count too.

    Args:
        queries: the queries allowed (>= 1).
        enabled: a disabled detector counts nothing and never fires.
        name: the name reported in anomalies.

    Example:
        >>> det = TimeBudget(2)
        >>> [det.update(i, None) is not None for i in range(4)]
        [False, False, True, True]
    """

    __slots__ = ("_seen", "enabled", "name", "queries")

    def __init__(self, queries: int = 30, *, enabled: bool = True, name: str = "time_budget") -> None:
        self.queries = check_int("queries", queries, 1)
        self.enabled = bool(enabled)
        self.name = name
        self._seen = 0

    def update(self, step: int, plan: Plan | None) -> Anomaly | None:
        """Count the query; fire once the budget is spent."""
        if not self.enabled:
            return None
        self._seen += 1
        if self._seen <= self.queries:
            return None
        return Anomaly(self.name, step, f"time budget spent: query {self._seen} > {self.queries}")

    def reset(self) -> None:
        """Start counting again."""
        self._seen = 0

    def state_dict(self) -> dict[str, Any]:
        """The queries counted."""
        return {"seen": self._seen}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output."""
        try:
            self._seen = int(state["seen"])
        except (KeyError, TypeError, ValueError) as err:
            raise StateError(f"{self.name}: bad saved state: {err!r}") from None

    def __repr__(self) -> str:
        return f"TimeBudget(queries={self.queries}, enabled={self.enabled}, name={self.name!r})"


class TimeBudgetConfig(DetectorConfig):
    """Settings of :class:`TimeBudget`."""

    type: Literal["time_budget"] = "time_budget"
    queries: int = Field(30, ge=1, description="queries allowed")

    label: ClassVar[str] = "time"
    calibration: ClassVar[dict[str, Axis]] = {
        "queries": Axis(tuple(range(4, 101, 2)), "high"),
    }

    def progress_bounds(self) -> dict[str, int]:
        """Episodes of at most ``queries`` queries never fire it."""
        return {"max_queries": self.queries}

    def build(self) -> TimeBudget:
        """The detector."""
        return TimeBudget(self.queries, enabled=self.enabled, name=self.detector_name)
