"""The state recorder: a bounded FIFO of readings, each tagged with the query index it came from."""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from operator import itemgetter
from typing import Generic, NamedTuple, TypeVar

from progress_monitor.errors import ConfigError

__all__ = ["Reading", "StateRecorder"]

T = TypeVar("T")
_STEP, _VALUE = itemgetter(0), itemgetter(1)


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

    __slots__ = ("_capacity", "_items")

    def __init__(self, capacity: int) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ConfigError("capacity", capacity, "must be an integer >= 1")
        self._capacity = capacity
        self._items: deque[Reading[T]] = deque(maxlen=capacity)

    @property
    def capacity(self) -> int:
        """How many readings are kept."""
        return self._capacity

    def record(self, step: int, value: T) -> None:
        """Append a reading; the oldest one drops out when the recorder is full."""
        self._items.append(Reading(step, value))

    def clear(self) -> None:
        """Forget every reading."""
        self._items.clear()

    @property
    def full(self) -> bool:
        """Whether ``capacity`` readings are held."""
        return len(self._items) == self._capacity

    @property
    def readings(self) -> tuple[Reading[T], ...]:
        """The readings, oldest first."""
        return tuple(self._items)

    @property
    def values(self) -> tuple[T, ...]:
        """The recorded values, oldest first."""
        return tuple(map(_VALUE, self._items))

    @property
    def steps(self) -> tuple[int, ...]:
        """The query index of each reading, oldest first."""
        return tuple(map(_STEP, self._items))

    def __len__(self) -> int:
        return len(self._items)

    def __iter__(self) -> Iterator[Reading[T]]:
        return iter(tuple(self._items))

    def __getitem__(self, index: int) -> Reading[T]:
        return self._items[index]

    def __repr__(self) -> str:
        return f"StateRecorder(capacity={self._capacity}, readings={list(self._items)!r})"
