"""Subtask segmentation: where each subtask of a demonstration completes.

A segmentation is a tuple of :class:`Segment` values in time order. Segment ``k`` covers frames
``start..end`` (inclusive) and *completes* at ``end``: its completion point is the gripper track at
``end``. Frames after the last ``end`` belong to no subtask (remaining count 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from spr_reference.curation.episode import DemoEpisode
from spr_reference.curation.errors import CurationError

__all__ = ["GripperSegmenter", "Retry", "Segment", "Segmenter", "check_segments", "debounced_transitions"]


@dataclass(frozen=True, slots=True)
class Retry:
    """A failed attempt at a subtask, before the attempt that completed it.

    Args:
        end: the frame the attempt completed the subtask (a grasp: the gripper closed).
        regress: the first frame where the subtask is ahead again (the object was lost); the
            frames ``end + 1 .. regress - 1`` count the subtask as done.

    Example:
        >>> Retry(27, 44).regress
        44
    """

    end: int
    regress: int


@dataclass(frozen=True, slots=True)
class Segment:
    """One subtask: frames ``start..end`` inclusive; it completes at ``end``.

    Args:
        start: first frame.
        end: completion frame (``>= start``).
        description: what the subtask does, or ``None`` to take one from the task's templates.
        kind: ``"grasp"``, ``"release"``, ``"hold"`` (ends with the episode, gripper still closed) or
            ``"annotated"``; templates use it.
        retries: failed attempts at this subtask before ``end``, in time order (re-grasps,
            :mod:`spr_reference.curation.regrasp`); each lies in ``start .. end``.

    Example:
        >>> Segment(0, 41, kind="grasp").end
        41
    """

    start: int
    end: int
    description: str | None = None
    kind: str = "annotated"
    retries: tuple[Retry, ...] = ()


@runtime_checkable
class Segmenter(Protocol):
    """Splits a demonstration into subtasks."""

    def segment(self, episode: DemoEpisode) -> tuple[Segment, ...]:
        """The subtasks of ``episode``, in time order."""
        ...


def debounced_transitions(closed: NDArray[np.bool_], min_duration: int) -> list[int]:
    """Frames where the debounced gripper state changes.

    The state starts as the value of the first run lasting at least ``min_duration`` frames (or
    ``closed[0]`` if none does); a later run of frames with the other value becomes a transition
    (at its first frame) only if it lasts at least ``min_duration`` frames. Shorter runs are
    chatter and are ignored, including short runs at the episode's start and end.

    Example:
        >>> debounced_transitions(np.array([0, 0, 0, 1, 0, 0, 1, 1, 1], bool), 3)
        [6]
    """
    if min_duration < 1:
        raise ValueError(f"min_duration must be >= 1, actual value: {min_duration}")
    values = np.asarray(closed, dtype=bool)
    if values.size == 0:
        return []
    starts = np.flatnonzero(np.diff(values.astype(np.int8))) + 1
    run_starts = np.concatenate([[0], starts])
    run_ends = np.concatenate([starts, [values.size]])
    lengths = run_ends - run_starts
    long_runs = np.flatnonzero(lengths >= min_duration)
    state = bool(values[run_starts[long_runs[0]]]) if long_runs.size else bool(values[0])
    out: list[int] = []
    for begin, stop in zip(run_starts.tolist(), run_ends.tolist(), strict=True):
        value = bool(values[begin])
        if value != state and stop - begin >= min_duration:
            out.append(begin)
            state = value
    return out


@dataclass(frozen=True, slots=True)
class GripperSegmenter:
    """Subtasks from debounced gripper open/close transitions.

    Each accepted close ends a ``"grasp"`` subtask, each accepted open a ``"release"`` subtask, at
    the transition frame (the first frame of the new state). If the gripper is still closed at the
    end (a lift), the last frame ends a ``"hold"`` subtask when ``hold_at_end`` is set.

    Args:
        threshold: the signal is *closed* where it is above this value.
        min_duration: frames a new gripper state must last to count (debouncing).
        hold_at_end: end a final ``"hold"`` subtask at the last frame when the gripper ends closed.

    Example:
        >>> ep = DemoEpisode("d", "lift", np.c_[np.zeros((10, 6)), [-1] * 4 + [1] * 6])
        >>> [(s.start, s.end, s.kind) for s in GripperSegmenter(min_duration=3).segment(ep)]
        [(0, 4, 'grasp'), (5, 9, 'hold')]
    """

    threshold: float = 0.0
    min_duration: int = 5
    hold_at_end: bool = True

    def __post_init__(self) -> None:
        if self.min_duration < 1:
            raise ValueError(f"min_duration must be >= 1, actual value: {self.min_duration}")

    def segment(self, episode: DemoEpisode) -> tuple[Segment, ...]:
        """The subtasks of ``episode`` (see the class docstring)."""
        assert episode.gripper is not None  # DemoEpisode fills it in
        closed = episode.gripper > self.threshold
        segments: list[Segment] = []
        start = 0
        for frame in debounced_transitions(closed, self.min_duration):
            segments.append(Segment(start, frame, kind="grasp" if closed[frame] else "release"))
            start = frame + 1
        last = episode.length - 1
        debounced_closed = (
            segments[-1].kind == "grasp" if segments else _initial_state(closed, self.min_duration)
        )
        if self.hold_at_end and debounced_closed and start <= last:
            segments.append(Segment(start, last, kind="hold"))
        return tuple(segments)


def _initial_state(closed: NDArray[np.bool_], min_duration: int) -> bool:
    values = closed.astype(np.int8)
    run = 1
    for i in range(1, values.size + 1):
        if i == values.size or values[i] != values[i - 1]:
            if run >= min_duration:
                return bool(values[i - 1])
            run = 1
        else:
            run += 1
    return bool(values[0])


def check_segments(segments: tuple[Segment, ...], length: int, demo: str | None = None) -> None:
    """Raise :class:`CurationError` unless the segments are ordered, disjoint and inside ``length``."""
    previous_end = -1
    for i, seg in enumerate(segments):
        if not 0 <= seg.start <= seg.end < length:
            raise CurationError(
                f"segment {i} must satisfy 0 <= start <= end < {length}, actual: {seg.start}..{seg.end}",
                demo=demo,
                frame=seg.end if 0 <= seg.end < length else None,
            )
        if seg.start <= previous_end:
            raise CurationError(
                f"segment {i} starts at {seg.start}, before the end of segment {i - 1} ({previous_end})",
                demo=demo,
                frame=seg.start,
            )
        after = seg.start - 1
        for j, retry in enumerate(seg.retries):
            if not after < retry.end < retry.regress <= seg.end:
                raise CurationError(
                    f"retry {j} of segment {i} must satisfy {after} < end < regress <= {seg.end}, "
                    f"actual: end {retry.end}, regress {retry.regress}",
                    demo=demo,
                    frame=retry.end if 0 <= retry.end < length else None,
                )
            after = retry.regress - 1
        previous_end = seg.end
