"""``WindowDetector``: the shared machinery of detectors that judge a window of recent readings."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, Generic, TypeVar

from progress_monitor._errors import StateError
from progress_monitor._plan import Plan
from progress_monitor._recorder import StateRecorder
from progress_monitor.detectors._base import Anomaly, MissingPolicy, check_int, check_missing_policy

__all__ = ["WindowDetector"]

T = TypeVar("T")


class WindowDetector(ABC, Generic[T]):
    """Records one value per query in a :class:`StateRecorder` and judges the window.

    Subclasses say which value a plan gives (:meth:`read`, ``None`` when absent) and when the
    window is anomalous (:meth:`judge`); this class handles ``enabled``, the missing-reading
    policy, ``reset`` and saving state. Readings are saved as they are; a detector whose readings
    are not plain JSON data overrides :meth:`encode` and :meth:`decode`.
    """

    __slots__ = ("_history", "_record", "enabled", "name", "on_missing", "window")

    def __init__(
        self, window: int, *, on_missing: MissingPolicy, enabled: bool, name: str, minimum: int = 2
    ) -> None:
        self.window = check_int("window", window, minimum)
        self.on_missing = check_missing_policy(on_missing)
        self.enabled = bool(enabled)
        self.name = name
        self._history: StateRecorder[T] = StateRecorder(window)
        # The recording hook, bound once: the history's own record unless a subclass overrides
        # record (one call fewer per query for the plain detectors).
        plain = type(self).record is WindowDetector.record
        self._record: Callable[[int, T], None] = self._history.record if plain else self.record

    @property
    def history(self) -> StateRecorder[T]:
        """The recorded readings (read-only use)."""
        return self._history

    def reset(self) -> None:
        """Forget all readings."""
        self._history.clear()

    @abstractmethod
    def read(self, plan: Plan) -> T | None:
        """The value this detector records for ``plan``, or ``None`` if the plan has none."""

    @abstractmethod
    def judge(self, step: int) -> Anomaly | None:
        """Check the rule on the current window, right after the reading of query ``step``."""

    def update(self, step: int, plan: Plan | None) -> Anomaly | None:
        """Record the reading of ``plan`` (if any) and check the rule."""
        if not self.enabled:
            return None
        value = None if plan is None else self.read(plan)
        if value is None:
            if self.on_missing == "reset":
                self.reset()
            return None
        self._record(step, value)
        return self.judge(step)

    def record(self, step: int, value: T) -> None:
        """Add a reading to the history (a detector that filters readings overrides this)."""
        self._history.record(step, value)

    def encode(self, value: T) -> Any:
        """A reading as plain JSON data (for :meth:`state_dict`); the identity by default."""
        return value

    def decode(self, data: Any) -> T:
        """Inverse of :meth:`encode`; raises ``TypeError``/``ValueError`` on bad data."""
        return data  # type: ignore[no-any-return]

    def state_dict(self) -> dict[str, Any]:
        """The history as plain data, for :meth:`load_state_dict`."""
        return {"history": [[r.step, self.encode(r.value)] for r in self._history]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a history saved by :meth:`state_dict`."""
        try:
            readings = [(int(s), self.decode(v)) for s, v in state["history"]]
        except (KeyError, TypeError, ValueError) as err:
            raise StateError(f"{self.name}: bad saved state: {err!r}") from None
        self._history.clear()
        for s, v in readings[-self.window :]:
            self._history.record(s, v)
