"""The state recorder: a bounded FIFO of readings, each tagged with the query index it came from."""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from typing import Generic, NamedTuple, TypeVar

from progress_monitor._errors import ConfigError

__all__ = ["Reading", "StateRecorder"]

T = TypeVar("T")


class Reading(NamedTuple, Generic[T]):
    """One recorded value and the index of the model query that produced it."""

    step: int
    value: T


class StateRecorder(Generic[T]):
    """A FIFO of the last ``capacity`` readings (oldest first), as in the SPR state recorder.

    Each detector keeps one: :class:`~progress_monitor.CountRegression` records the last 4
    remaining-subtask counts, :class:`~progress_monitor.TrajectoryStagnation` the last 8 planned
    trajectories (the paper's defaults).

    Example:
        >>> rec = StateRecorder[int](capacity=2)
        >>> rec.record(0, 3); rec.record(1, 3); rec.record(2, 4)
        >>> rec.values, rec.steps
        ((3, 4), (1, 2))
    """

    # Steps and values in two deques of the same length: recording is two appends and
    # ``values`` one copy, which every detector reads at every query; Readings are built on demand.
    __slots__ = ("_capacity", "_steps", "_values")

    def __init__(self, capacity: int) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ConfigError("capacity", capacity, "must be an integer >= 1")
        self._capacity = capacity
        self._steps: deque[int] = deque(maxlen=capacity)
        self._values: deque[T] = deque(maxlen=capacity)

    @property
    def capacity(self) -> int:
        """How many readings are kept."""
        return self._capacity

    def record(self, step: int, value: T) -> None:
        """Append a reading; the oldest one drops out when the recorder is full."""
        self._steps.append(step)
        self._values.append(value)

    def clear(self) -> None:
        """Forget every reading."""
        self._steps.clear()
        self._values.clear()

    @property
    def full(self) -> bool:
        """Whether ``capacity`` readings are held."""
        return len(self._values) == self._capacity

    @property
    def readings(self) -> tuple[Reading[T], ...]:
        """The readings, oldest first."""
        return tuple(map(Reading, self._steps, self._values))

    @property
    def values(self) -> tuple[T, ...]:
        """The recorded values, oldest first."""
        return tuple(self._values)

    @property
    def steps(self) -> tuple[int, ...]:
        """The query index of each reading, oldest first."""
        return tuple(self._steps)

    def __len__(self) -> int:
        return len(self._values)

    def __iter__(self) -> Iterator[Reading[T]]:
        return iter(self.readings)

    def __getitem__(self, index: int) -> Reading[T]:
        return Reading(self._steps[index], self._values[index])

    def __repr__(self) -> str:
        return f"StateRecorder(capacity={self._capacity}, readings={list(self.readings)!r})"
