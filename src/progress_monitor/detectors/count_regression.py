"""Count regression: the remaining-subtask count rising (or collapsing) persistently."""

from __future__ import annotations

from typing import Any

from progress_monitor.detectors.base import Anomaly, MissingPolicy, check_int, check_missing_policy
from progress_monitor.errors import ConfigError, StateError
from progress_monitor.plan import Plan
from progress_monitor.recorder import StateRecorder

__all__ = ["CountRegression"]


class CountRegression:
    """Fires when the predicted number of remaining subtasks rises persistently.

    The last ``window`` counts are kept. The newest ``confirm`` of them are the *recent*
    readings; every older reading in the window is a *reference*. The detector needs at least
    ``confirm + 1`` readings, and fires an *increase* when every recent reading is at least
    ``rise`` above every reference, or (when ``drop`` is set) a *decrease* when every recent
    reading is at least ``drop`` below every reference.

    With the defaults (``window=4, confirm=2, rise=1``) this is exactly the public SPR rule: with
    three readings ``c[-2] >= c[-3] + 1 and c[-1] >= c[-3] + 1``; with four, the same must also hold
    against ``c[-4]``, so a single noisy reading never fires.

    Args:
        window: how many counts are kept (>= ``confirm + 1``).
        confirm: how many recent readings must all show the change (>= 1).
        rise: the increase that counts as a regression (>= 1).
        drop: the decrease that also fires, or ``None`` to ignore decreases.
        on_missing: what a query without a count does (see :data:`MissingPolicy`).
        enabled: a disabled detector records nothing and never fires.
        name: the name reported in anomalies.

    Example:
        >>> from progress_monitor import Plan
        >>> det = CountRegression()
        >>> [det.update(i, Plan(count=c)) is not None for i, c in enumerate([1, 2, 2])]
        [False, False, True]
    """

    __slots__ = ("_history", "confirm", "drop", "enabled", "name", "on_missing", "rise", "window")

    def __init__(
        self,
        window: int = 4,
        *,
        confirm: int = 2,
        rise: int = 1,
        drop: int | None = None,
        on_missing: MissingPolicy = "skip",
        enabled: bool = True,
        name: str = "count_regression",
    ) -> None:
        self.confirm = check_int("confirm", confirm, 1)
        self.window = check_int("window", window, 2)
        if window < confirm + 1:
            raise ConfigError("window", window, f"must be >= confirm + 1 = {confirm + 1}")
        self.rise = check_int("rise", rise, 1)
        self.drop = None if drop is None else check_int("drop", drop, 1)
        self.on_missing = check_missing_policy(on_missing)
        self.enabled = bool(enabled)
        self.name = name
        self._history: StateRecorder[int] = StateRecorder(window)

    @property
    def history(self) -> StateRecorder[int]:
        """The recorded counts (read-only use)."""
        return self._history

    def reset(self) -> None:
        """Forget all counts."""
        self._history.clear()

    def update(self, step: int, plan: Plan | None) -> Anomaly | None:
        """Record the count of ``plan`` (if any) and check the rule."""
        if not self.enabled:
            return None
        count = None if plan is None else plan.count
        if count is None:
            if self.on_missing == "reset":
                self._history.clear()
            return None
        history = self._history
        history.record(step, count)
        if len(history) <= self.confirm:
            return None
        counts = history.values
        recent = counts[-self.confirm :]
        references = counts[: -self.confirm]
        low, high = min(recent), max(recent)
        top_ref, bottom_ref = max(references), min(references)
        if low >= top_ref + self.rise:
            return Anomaly(
                self.name,
                step,
                f"remaining-subtask count rose: recent {list(recent)} are all >= "
                f"{self.rise} above earlier {list(references)}",
            )
        if self.drop is not None and high <= bottom_ref - self.drop:
            return Anomaly(
                self.name,
                step,
                f"remaining-subtask count collapsed: recent {list(recent)} are all >= "
                f"{self.drop} below earlier {list(references)}",
            )
        return None

    def state_dict(self) -> dict[str, Any]:
        """The history as plain data, for :meth:`load_state_dict`."""
        return {"history": [[r.step, r.value] for r in self._history]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a history saved by :meth:`state_dict`."""
        try:
            readings = [(int(s), int(v)) for s, v in state["history"]]
        except (KeyError, TypeError, ValueError) as err:
            raise StateError(f"{self.name}: bad saved state: {err!r}") from None
        self._history.clear()
        for s, v in readings[-self.window :]:
            self._history.record(s, v)

    def __repr__(self) -> str:
        return (
            f"CountRegression(window={self.window}, confirm={self.confirm}, rise={self.rise}, "
            f"drop={self.drop}, on_missing={self.on_missing!r}, enabled={self.enabled}, "
            f"name={self.name!r})"
        )
