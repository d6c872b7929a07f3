"""Count regression: the remaining-subtask count rising (or collapsing) persistently."""

from __future__ import annotations

from typing import Any, ClassVar, Literal

from pydantic import Field, model_validator

from progress_monitor._errors import ConfigError
from progress_monitor._plan import Plan
from progress_monitor.detectors._base import Anomaly, MissingPolicy, check_int
from progress_monitor.detectors._spec import Axis, DetectorConfig
from progress_monitor.detectors._window import WindowDetector

__all__ = ["CountRegression", "CountRegressionConfig", "CountRuleConfig"]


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
        counts = self._history.values
        confirm = self.confirm
        if len(counts) <= confirm:
            return None
        recent = counts[-confirm:]
        references = counts[:-confirm]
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


class CountRuleConfig(DetectorConfig):
    """The count-regression rule's settings, shared by :class:`CountRegressionConfig` and the
    debounced variant."""

    window: int = Field(4, ge=2, le=1000, description="counts kept")
    confirm: int = Field(2, ge=1, description="recent readings that must all show the change")
    rise: int = Field(1, ge=1, description="increase that counts as a regression")
    drop: int | None = Field(None, ge=1, description="decrease that also fires; None to ignore")
    on_missing: MissingPolicy = "skip"

    @model_validator(mode="after")
    def _window_holds_confirm(self) -> CountRuleConfig:
        if self.window < self.confirm + 1:
            raise ValueError(f"window ({self.window}) must be >= confirm + 1 ({self.confirm + 1})")
        return self

    def progress_bounds(self) -> dict[str, int]:
        """A count falling by less than ``drop`` per query never fires (no bound without ``drop``)."""
        return {} if self.drop is None else {"max_decrease": self.drop - 1}

    def rule(self) -> dict[str, Any]:
        """The keyword arguments of the rule, for ``build()``."""
        return {
            "confirm": self.confirm,
            "rise": self.rise,
            "drop": self.drop,
            "on_missing": self.on_missing,
            "enabled": self.enabled,
            "name": self.detector_name,
        }


class CountRegressionConfig(CountRuleConfig):
    """Settings of :class:`CountRegression` (see its docs for the rule).

    Example:
        >>> CountRegressionConfig(window=6).build()  # doctest: +NORMALIZE_WHITESPACE
        CountRegression(window=6, confirm=2, rise=1, drop=None, on_missing='skip', enabled=True,
                        name='count_regression')
    """

    type: Literal["count_regression"] = "count_regression"

    label: ClassVar[str] = "count"
    calibration: ClassVar[dict[str, Axis]] = {
        "window": Axis((3, 4, 5, 6, 8), "high"),
        "confirm": Axis((2,), "split"),
    }

    def build(self) -> CountRegression:
        """The detector."""
        return CountRegression(self.window, **self.rule())

    def regression_latency(self) -> tuple[int, int]:
        """After ``window`` equal counts, a rise of ``rise`` that stays fires at its ``confirm``-th
        reading."""
        return self.window, self.confirm
