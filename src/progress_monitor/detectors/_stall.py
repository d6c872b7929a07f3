"""Progress stall: the remaining-subtask count reaching no new low for too many queries."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, ClassVar, Literal, cast

from pydantic import Field, field_validator, model_validator

from progress_monitor._errors import ConfigError, StateError
from progress_monitor._plan import MAX_COUNT, Plan
from progress_monitor.detectors._base import Anomaly, MissingPolicy, check_int, check_missing_policy
from progress_monitor.detectors._spec import Axis, DetectorConfig

__all__ = ["ProgressStall", "ProgressStallConfig", "StallRecorder", "StallSegments"]

StallSegments = tuple[tuple[int, tuple[int, ...]], ...]
"""What :class:`StallRecorder` saw: per low of the count, in order, ``(count, steps of its readings)``."""


def _thresholds(value: Mapping[int, int] | None) -> dict[int, int]:
    out = {}
    for count, limit in (value or {}).items():
        check_int("thresholds", count, 0)
        out[int(count)] = check_int(f"thresholds[{count}]", limit, 1)
    return dict(sorted(out.items()))


class ProgressStall:
    """Fires when the remaining-subtask count has reached no new low for more than ``T`` queries.

    The detector keeps the lowest count read since the last reset (the *best progress*) and how many
    readings were taken at it, counting the reading that reached it. It fires when that number
    exceeds ``T(best)``: ``thresholds[best]`` if given, else ``default`` (``None``: never at that
    count). A count that rises again (a drop) or flickers back and forth does not restart the
    clock; only a new low does. This is the failure the count-regression rules cannot see: a failed
    grasp after which the model keeps writing the same count.

    With ``confirm = K > 1`` a lower count is progress only once ``K`` readings in a row are below
    the best count (a debounced count): a single flicker to a lower count (1 among 2s while the
    gripper closes) does not move the detector to the lower count's limit. The readings of the run
    count at the highest count among them, from the first of them; until the run is long enough
    they also count at the old best, whose limit still applies. The run's readings after its last
    one at that highest count (already lower) begin the next run.

    Args:
        thresholds: count -> the most queries allowed at that best count (each >= 1).
        default: the limit for counts not in ``thresholds`` (``None``: never fire at them).
        confirm: readings in a row below the best count that make a new low (>= 1; 1: the first).
        on_missing: what a query without a count does (see :data:`MissingPolicy`).
        enabled: a disabled detector records nothing and never fires.
        name: the name reported in anomalies.

    Example:
        >>> det = ProgressStall({1: 3}, default=None)
        >>> [det.update(i, Plan(count=c)) is not None for i, c in enumerate([2, 2, 2, 2, 2, 1, 2, 1, 1])]
        [False, False, False, False, False, False, False, False, True]
        >>> det = ProgressStall({2: 4, 1: 3}, default=None, confirm=2)  # the lone 1 is not progress
        >>> [det.update(i, Plan(count=c)) is not None for i, c in enumerate([2, 2, 1, 2, 2])]
        [False, False, False, False, True]
    """

    __slots__ = (
        "_best",
        "_pending",
        "_since",
        "_start",
        "confirm",
        "default",
        "enabled",
        "name",
        "on_missing",
        "thresholds",
    )

    def __init__(
        self,
        thresholds: Mapping[int, int] | None = None,
        *,
        default: int | None = 30,
        confirm: int = 1,
        on_missing: MissingPolicy = "skip",
        enabled: bool = True,
        name: str = "progress_stall",
    ) -> None:
        self.thresholds = _thresholds(thresholds)
        self.default = None if default is None else check_int("default", default, 1)
        self.confirm = check_int("confirm", confirm, 1)
        self.on_missing = check_missing_policy(on_missing)
        self.enabled = bool(enabled)
        self.name = name
        self._best: int | None = None
        self._since = 0
        self._start = 0
        self._pending: list[tuple[int, int]] = []  # (step, count) of the run below the best so far

    def limit(self, count: int) -> int | None:
        """``T(count)``: the queries allowed at best count ``count`` (``None``: no limit)."""
        return self.thresholds.get(count, self.default)

    def reset(self) -> None:
        """Forget the best count."""
        self._best, self._since, self._start, self._pending = None, 0, 0, []

    def update(self, step: int, plan: Plan | None) -> Anomaly | None:
        """Record the count of ``plan`` (if any) and check the limit."""
        if not self.enabled:
            return None
        count = None if plan is None else plan.count
        if count is None:
            if self.on_missing == "reset":
                self.reset()
            return None
        if self._best is None or (count < self._best and self.confirm == 1):  # the first, or a new low
            self._best, self._since, self._start = count, 1, step
            self._note(step, (step,))
        elif count < self._best:
            self._pending.append((step, count))
            if len(self._pending) >= self.confirm:  # a new low: its run's readings count at it
                run = self._pending
                steps = tuple(s for s, _ in run)
                top = max(c for _, c in run)
                after = max(i for i, (_, c) in enumerate(run) if c == top) + 1
                # the readings after the run's last one at its highest count start the next run
                self._best, self._since, self._start, self._pending = top, len(steps), steps[0], run[after:]
                self._note(step, steps)
            else:
                self._since += 1
                self._note(step, None)
        else:
            if self._pending:
                self._pending = []
            self._since += 1
            self._note(step, None)
        best = self._best
        limit = self.limit(best)
        if limit is None or self._since <= limit:
            return None
        return Anomaly(
            self.name,
            step,
            f"no progress: the remaining-subtask count has not gone below {best} for "
            f"{self._since} queries (since step {self._start}; limit {limit})",
        )

    def _note(self, step: int, new_low: tuple[int, ...] | None) -> None:
        """Called after each reading; ``new_low``: the steps of the readings at the new best count
        it set (the reading's own step last), ``None``: it set none. For subclasses."""

    def state_dict(self) -> dict[str, Any]:
        """The best count, its clock and the unconfirmed run below it, as plain data."""
        pending = [list(p) for p in self._pending]
        return {"best": self._best, "since": self._since, "start": self._start, "pending": pending}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output (a state saved before ``confirm`` existed has no run)."""
        try:
            best = None if state["best"] is None else int(state["best"])
            since, start = int(state["since"]), int(state["start"])
            pending = [(int(s), int(c)) for s, c in state.get("pending", ())]
        except (KeyError, TypeError, ValueError) as err:
            raise StateError(f"{self.name}: bad saved state: {err!r}") from None
        self._best, self._since, self._start, self._pending = best, since, start, pending

    def __repr__(self) -> str:
        return (
            f"ProgressStall(thresholds={self.thresholds}, default={self.default}, confirm={self.confirm}, "
            f"on_missing={self.on_missing!r}, enabled={self.enabled}, name={self.name!r})"
        )


class StallRecorder(ProgressStall):
    """A never-firing :class:`ProgressStall` that records the segments it times.

    Replayed over an episode (with the monitor's rules: skipped rewind answers, resets), it keeps
    for each low of the count the steps of the readings taken at it (:data:`StallSegments`). From
    them :func:`first_stall` says where a :class:`ProgressStall` with any thresholds first fires,
    without replaying again; calibration uses this to fit the thresholds after one pass.
    """

    __slots__ = ("_segments",)

    def __init__(
        self, *, confirm: int = 1, on_missing: MissingPolicy = "skip", name: str = "stall_recorder"
    ) -> None:
        super().__init__(default=None, confirm=confirm, on_missing=on_missing, name=name)
        self._segments: list[tuple[int, list[int]]] = []

    @property
    def segments(self) -> StallSegments:
        """Everything recorded since the recorder was made (resets start a new segment)."""
        return tuple((count, tuple(steps)) for count, steps in self._segments)

    def clear(self) -> None:
        """Forget the segments (for the next episode)."""
        self.reset()
        self._segments = []

    def _note(self, step: int, new_low: tuple[int, ...] | None) -> None:
        if new_low is None:
            self._segments[-1][1].append(step)
        else:  # the run's earlier readings stay in the segment before too: they counted there
            assert self._best is not None
            self._segments.append((self._best, list(new_low)))


def first_stall(segments: StallSegments, detector: ProgressStall) -> int | None:
    """The step at which ``detector`` first fires on the recorded segments (``None``: never)."""
    for count, steps in segments:
        limit = detector.limit(count)
        if limit is not None and len(steps) > limit:
            return steps[limit]
    return None


def longest_stalls(episodes: Iterable[StallSegments]) -> dict[int, int]:
    """Count -> the most readings any episode spent at that best count."""
    out: dict[int, int] = {}
    for segments in episodes:
        for count, steps in segments:
            out[count] = max(out.get(count, 0), len(steps))
    return dict(sorted(out.items()))


class ProgressStallConfig(DetectorConfig):
    """Settings of :class:`ProgressStall`. ``thresholds`` keys may be strings in JSON (``{"1": 20}``).

    Calibration *fits* this detector: from a profile of successful rollouts it takes, per count,
    the longest time a success spent at that best count, ``m_c``, and searches the chain
    ``T_c = ceil(scale * m_c)`` over ``scale`` (``default`` becomes the largest ``T_c``). With
    ``confirm > 1`` the profile is recorded with the same debouncing and every ``T_c`` of a count
    above 0 is at least ``confirm`` (a lower count must be able to confirm before the limit).

    Example:
        >>> ProgressStallConfig(thresholds={"1": 12}, default=20).build().limit(1)
        12
    """

    type: Literal["progress_stall"] = "progress_stall"
    thresholds: dict[int, int] = Field(default_factory=dict, description="count -> queries allowed")
    default: int | None = Field(30, ge=1, description="queries allowed at other counts; None: no limit")
    confirm: int = Field(1, ge=1, le=1000, description="readings in a row below the best that make a new low")
    on_missing: MissingPolicy = "skip"

    label: ClassVar[str] = "stall"
    calibration: ClassVar[dict[str, Axis]] = {
        "scale": Axis((4.0, 3.0, 2.5, 2.0, 1.75, 1.5, 1.25, 1.1, 1.0, 0.9, 0.8, 0.7, 0.6, 0.5), "high"),
    }
    fitted: ClassVar[bool] = True

    @field_validator("thresholds")
    @classmethod
    def _valid_thresholds(cls, value: dict[int, int]) -> dict[int, int]:
        for count, limit in value.items():
            if not 0 <= count <= MAX_COUNT:
                raise ValueError(f"count {count} must be in [0, {MAX_COUNT}]")
            if limit < 1:
                raise ValueError(f"the limit of count {count} must be >= 1, actual value: {limit}")
        return dict(sorted(value.items()))

    @model_validator(mode="after")
    def _confirm_fits_the_limits(self) -> ProgressStallConfig:
        short = {c: t for c, t in self._lowerable_limits().items() if t < self.confirm}
        if short:
            why = f"a lower count needs {self.confirm} readings, more than the limits {short} allow"
            raise ConfigError("progress_stall.confirm", self.confirm, why)
        return self

    def _lowerable_limits(self) -> dict[int | str, int]:
        """The limits of the counts a lower count can follow (all but 0; ``default`` as ``"default"``)."""
        out: dict[int | str, int] = {c: t for c, t in self.thresholds.items() if c > 0}
        if self.default is not None:
            out["default"] = self.default
        return out

    def build(self) -> ProgressStall:
        """The detector."""
        return ProgressStall(
            self.thresholds,
            default=self.default,
            confirm=self.confirm,
            on_missing=self.on_missing,
            enabled=self.enabled,
            name=self.detector_name,
        )

    def progress_bounds(self) -> dict[str, int]:
        """A new lowest count at least every ``min(T) - confirm + 1`` queries never fires (the
        readings that confirm a new low also count at the old one; count 0's own limit whole)."""
        limits = [t - self.confirm + 1 for t in self._lowerable_limits().values()]
        if 0 in self.thresholds:
            limits.append(self.thresholds[0])
        return {"max_plateau": min(limits)} if limits else {}

    def recorder(self) -> StallRecorder:
        """The recorder calibration replays (same debouncing and missing-reading policy)."""
        return StallRecorder(confirm=self.confirm, on_missing=self.on_missing)

    def first_firing(self, segments: StallSegments) -> int | None:
        """Where this configuration first fires on recorded segments."""
        return first_stall(segments, self.build())

    def fit_chain(
        self, profile: Sequence[StallSegments], grid: Mapping[str, Sequence[Any]] | None = None
    ) -> tuple[ProgressStallConfig, ...]:
        """The chain over ``scale`` (most conservative first) fitted to ``profile`` (empty: none).

        Raises:
            ConfigError: a scale is not a positive number.
        """
        (scales, _), *_ = self.calibration_axes(grid).values()
        for scale in scales:
            if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not scale > 0:
                raise ConfigError(f"{self.type}.scale", scales, "every value must be a number > 0")
        longest = longest_stalls(profile)
        if not longest:
            return ()
        chain: list[ProgressStallConfig] = []
        for scale in sorted(set(scales), reverse=True):
            limits = {
                c: max(self.confirm if c > 0 else 1, math.ceil(scale * m - 1e-9)) for c, m in longest.items()
            }
            config = cast(
                ProgressStallConfig, self.with_params(thresholds=limits, default=max(limits.values()))
            )
            if not chain or config != chain[-1]:
                chain.append(config)
        return tuple(chain)
