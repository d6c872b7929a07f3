"""Count regression: the remaining-subtask count rising (or collapsing) persistently."""

from __future__ import annotations

from typing import Any

from progress_monitor.detectors.base import Anomaly, MissingPolicy, check_int
from progress_monitor.detectors.window import WindowDetector
from progress_monitor.errors import ConfigError
from progress_monitor.plan import Plan

__all__ = ["CountRegression"]


class CountRegression(WindowDetector[int]):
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

    __slots__ = ("confirm", "drop", "rise")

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
        super().__init__(window, on_missing=on_missing, enabled=enabled, name=name)
        if window < confirm + 1:
            raise ConfigError("window", window, f"must be >= confirm + 1 = {confirm + 1}")
        self.rise = check_int("rise", rise, 1)
        self.drop = None if drop is None else check_int("drop", drop, 1)

    def read(self, plan: Plan) -> int | None:
        """The plan's remaining-subtask count."""
        return plan.count

    def judge(self, step: int) -> Anomaly | None:
        """Every recent count against every reference count (see the class docs)."""
        history = self._history
        if len(history) <= self.confirm:
            return None
        counts = history.values
        recent = counts[-self.confirm :]
        references = counts[: -self.confirm]
        if min(recent) >= max(references) + self.rise:
            return Anomaly(
                self.name,
                step,
                f"remaining-subtask count rose: recent {list(recent)} are all >= "
                f"{self.rise} above earlier {list(references)}",
            )
        if self.drop is not None and max(recent) <= min(references) - self.drop:
            return Anomaly(
                self.name,
                step,
                f"remaining-subtask count collapsed: recent {list(recent)} are all >= "
                f"{self.drop} below earlier {list(references)}",
            )
        return None

    def decode(self, data: Any) -> int:
        """A saved count."""
        return int(data)

    def __repr__(self) -> str:
        return (
            f"CountRegression(window={self.window}, confirm={self.confirm}, rise={self.rise}, "
            f"drop={self.drop}, on_missing={self.on_missing!r}, enabled={self.enabled}, "
            f"name={self.name!r})"
        )
