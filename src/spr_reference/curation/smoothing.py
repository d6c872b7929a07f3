"""Cleaning the gripper track: large-jump outliers interpolated, then a median filter per subtask.

Every smoother takes the ``(T, 2)`` float grid track and ``parts``, a ``(T,)`` non-decreasing array
giving each frame's subtask part (frames ``(end[k-1], end[k]]`` are part ``k``; the frames after the
last completion form the last part). :func:`discretise` then rounds down onto the integer grid.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from spr_reference.curation.episode import GRID_SIZE

__all__ = [
    "ComposedSmoother",
    "JumpOutlierFilter",
    "SegmentMedianFilter",
    "TrackSmoother",
    "compose",
    "discretise",
    "fill_missing",
    "part_bounds",
]


@runtime_checkable
class TrackSmoother(Protocol):
    """One cleaning step over a grid track."""

    def smooth(self, track: NDArray[np.float64], parts: NDArray[np.int64]) -> NDArray[np.float64]:
        """A cleaned copy of ``track`` (never modified in place)."""
        ...


def fill_missing(track: NDArray[np.float64]) -> NDArray[np.float64]:
    """``track`` with NaN frames linearly interpolated (held constant before the first / after the last).

    Raises:
        ValueError: every frame is NaN.
    """
    track = np.array(track, dtype=np.float64)
    good = np.isfinite(track).all(axis=1)
    if good.all():
        return track
    if not good.any():
        raise ValueError("the gripper track has no valid frame")
    frames = np.arange(len(track))
    for d in range(2):
        track[~good, d] = np.interp(frames[~good], frames[good], track[good, d])
    return track


def part_bounds(parts: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Per frame, the first and last frame of its part (``parts`` must be non-decreasing)."""
    parts = np.asarray(parts)
    change = np.flatnonzero(np.diff(parts)) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [len(parts)]]) - 1
    which = np.repeat(np.arange(len(starts)), np.diff(np.concatenate([starts, [len(parts)]])))
    return starts[which], stops[which]


def _window_median(
    track: NDArray[np.float64], half: int, lo: NDArray[np.int64], hi: NDArray[np.int64]
) -> NDArray[np.float64]:
    frames = np.arange(len(track))
    idx = np.clip(frames[:, None] + np.arange(-half, half + 1)[None, :], lo[:, None], hi[:, None])
    return np.asarray(np.median(track[idx], axis=1), dtype=np.float64)


def _shifted_window_median(track: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    n = len(track)
    if n <= window:
        return np.broadcast_to(np.median(track, axis=0), track.shape).copy()
    first = np.clip(np.arange(n) - window // 2, 0, n - window)
    return np.asarray(np.median(track[first[:, None] + np.arange(window)[None, :]], axis=1), dtype=np.float64)


def _predict(track: NDArray[np.float64], good: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Each frame predicted from the good frames: linear between them, extrapolated past the ends."""
    frames = np.arange(len(track), dtype=np.float64)
    idx = np.flatnonzero(good)
    out = np.empty_like(track)
    for d in range(2):
        out[:, d] = np.interp(frames, idx, track[idx, d])
    if len(idx) >= 2:
        for a, b, side in ((idx[0], idx[1], frames < idx[0]), (idx[-1], idx[-2], frames > idx[-1])):
            slope = (track[b] - track[a]) / (b - a)
            out[side] = track[a] + (frames[side] - a)[:, None] * slope
    return out


@dataclass(frozen=True, slots=True)
class JumpOutlierFilter:
    """Points that jump away from their neighbours are replaced by linear interpolation.

    A robust step scale is taken from the track itself: ``tau = max(min_jump, median(s) + k * 1.4826
    * MAD(s))`` over the step sizes ``s`` between consecutive frames. Suspects are the points farther
    than ``tau`` from the median of a ``window``-frame neighbourhood (a Hampel test; straight motion
    at any speed has deviation zero; near the ends the window is shifted inward). Outliers are then
    the points farther than ``tau`` from the track predicted from the non-suspects (interpolated,
    extrapolated linearly past the ends), so a good point next to an outlier run is kept. Runs of up
    to ``window // 2`` outliers are found. Outliers are replaced by linear interpolation between the
    nearest good frames (held constant before the first / after the last). Missing (NaN) points are
    filled first. This step ignores subtask parts: the true path is continuous across them.

    Args:
        window: odd neighbourhood size (frames).
        k: how many robust deviations above the median step count as a jump.
        min_jump: smallest jump (grid pixels) ever treated as an outlier.

    Example:
        >>> track = np.c_[np.arange(10.0), np.zeros(10)]; track[4] = (4.0, 90.0)
        >>> JumpOutlierFilter().smooth(track, np.zeros(10, int))[4].tolist()
        [4.0, 0.0]
    """

    window: int = 7
    k: float = 6.0
    min_jump: float = 4.0

    def __post_init__(self) -> None:
        if self.window < 3 or self.window % 2 == 0:
            raise ValueError(f"window must be odd and >= 3, actual value: {self.window}")

    def smooth(self, track: NDArray[np.float64], parts: NDArray[np.int64]) -> NDArray[np.float64]:
        """``track`` with outliers interpolated."""
        return self.clean(track)[0]

    def clean(self, track: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """The cleaned track and the ``(T,)`` mask of frames found to be outliers."""
        track = fill_missing(track)
        n = len(track)
        if n < 3:
            return track, np.zeros(n, dtype=bool)
        steps = np.linalg.norm(np.diff(track, axis=0), axis=1)
        med = float(np.median(steps))
        mad = float(np.median(np.abs(steps - med)))
        tau = max(self.min_jump, med + self.k * 1.4826 * mad)
        suspects = np.linalg.norm(track - _shifted_window_median(track, self.window), axis=1) > tau
        if not suspects.any() or suspects.sum() > n - 2:
            return track, np.zeros(n, dtype=bool)
        outliers = np.linalg.norm(track - _predict(track, ~suspects), axis=1) > tau
        if not outliers.any() or outliers.all():
            return track, np.zeros(n, dtype=bool)
        frames = np.arange(n)
        good = ~outliers
        for d in range(2):
            track[outliers, d] = np.interp(frames[outliers], frames[good], track[good, d])
        return track, outliers


@dataclass(frozen=True, slots=True)
class SegmentMedianFilter:
    """A running median of ``window`` frames that never reaches across a subtask boundary.

    Near a part's edges the window is clipped to the part (edge frames repeat), so a completion
    point is smoothed only with frames of its own subtask.

    Example:
        >>> track = np.c_[[0.0, 9.0, 0.0, 50.0, 60.0, 50.0], np.zeros(6)]
        >>> SegmentMedianFilter(3).smooth(track, np.array([0, 0, 0, 1, 1, 1]))[:, 0].tolist()
        [0.0, 0.0, 0.0, 50.0, 50.0, 50.0]
    """

    window: int = 3

    def __post_init__(self) -> None:
        if self.window < 1 or self.window % 2 == 0:
            raise ValueError(f"window must be odd and >= 1, actual value: {self.window}")

    def smooth(self, track: NDArray[np.float64], parts: NDArray[np.int64]) -> NDArray[np.float64]:
        """The median-filtered track."""
        track = np.asarray(track, dtype=np.float64)
        if self.window == 1 or len(track) == 0:
            return track.copy()
        lo, hi = part_bounds(parts)
        return _window_median(track, self.window // 2, lo, hi)


@dataclass(frozen=True, slots=True)
class ComposedSmoother:
    """Smoothers applied in order."""

    steps: tuple[TrackSmoother, ...]

    def smooth(self, track: NDArray[np.float64], parts: NDArray[np.int64]) -> NDArray[np.float64]:
        """``track`` through every step."""
        out = np.asarray(track, dtype=np.float64)
        for step in self.steps:
            out = step.smooth(out, parts)
        return out


def compose(steps: Sequence[TrackSmoother]) -> ComposedSmoother:
    """Chain smoothers: ``compose([JumpOutlierFilter(), SegmentMedianFilter(3)])``."""
    return ComposedSmoother(tuple(steps))


def discretise(track: NDArray[np.float64]) -> NDArray[np.int64]:
    """Grid points rounded down and clamped to ``[0, 255]`` (the harness's ``floor`` convention)."""
    return np.clip(np.floor(np.asarray(track, dtype=np.float64)), 0, GRID_SIZE - 1).astype(np.int64)
