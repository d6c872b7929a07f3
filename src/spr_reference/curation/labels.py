"""Per-frame supervision, vectorised over all frames of a demonstration.

For frame ``t`` with completion frames ``end[0] < end[1] < ...``:

- remaining count: subtasks with ``end >= t`` (a subtask still counts at its own completion frame);
- remaining subtasks: those, with their completion points ``point[end[k]]``;
- trajectory target: ``m = min(max_points, target - t + 1)`` track points at frames
  ``t + round(j * (target - t) / (m - 1))``, ``j = 0..m-1`` (rounding half up), where ``target`` is
  the next trajectory end ``>= t`` (the last frame when none is left);
- action chunk: actions ``t .. t + K - 1``; past the episode's end the chunk is padded (see
  :class:`LabelConfig`) and ``action_valid`` tells how many rows are real.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from progress_monitor import Plan, Point, Subtask

__all__ = ["VARIANTS", "FrameLabels", "LabelConfig", "Variant", "compute_labels", "sample_frames"]

Variant = Literal["full", "no-semantics", "baseline"]
VARIANTS: tuple[Variant, ...] = ("full", "no-semantics", "baseline")


@dataclass(frozen=True, slots=True)
class LabelConfig:
    """How labels are computed.

    Args:
        chunk: actions per chunk ``K``.
        max_points: most trajectory points (SPR uses 5).
        pad: how a chunk running past the last action is filled: ``"hold"`` (zero translation and
            rotation, the last gripper command: the robot stays put and keeps its grasp) or
            ``"repeat"`` (the last action again).
        action_decimals: actions are rounded to this many decimals, so the text stays short and reads
            back exactly.
        variant: ``"full"``, ``"no-semantics"`` (points only) or ``"baseline"`` (MolmoAct-style: a
            trajectory toward the final goal, no count, no subtasks).
        text_actions: write the action chunk into the target text (it is always in the labels).

    Example:
        >>> LabelConfig(chunk=4).chunk
        4
    """

    chunk: int = 8
    max_points: int = 5
    pad: Literal["hold", "repeat"] = "hold"
    action_decimals: int = 4
    variant: Variant = "full"
    text_actions: bool = True

    def __post_init__(self) -> None:
        if self.chunk < 1:
            raise ValueError(f"chunk must be >= 1, actual value: {self.chunk}")
        if not 1 <= self.max_points <= 32:
            raise ValueError(f"max_points must be in [1, 32], actual value: {self.max_points}")
        if self.pad not in ("hold", "repeat"):
            raise ValueError(f"pad must be 'hold' or 'repeat', actual value: {self.pad!r}")
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {list(VARIANTS)}, actual value: {self.variant!r}")
        if not 0 <= self.action_decimals <= 8:
            raise ValueError(f"action_decimals must be in [0, 8], actual value: {self.action_decimals}")


@dataclass(frozen=True)
class FrameLabels:
    """Labels of ``N`` consecutive training frames of one demonstration (forward or rewind).

    Attributes:
        frames: ``(N,)`` source frame index of each training frame (images come from there).
        count: ``(N,)`` remaining subtask count.
        first: ``(N,)`` index of the first remaining subtask; frame ``i``'s remaining subtasks are
            ``first[i] .. first[i] + count[i] - 1`` (a demo with re-grasps lists its subtasks once
            per attempt, :mod:`spr_reference.curation.regrasp`).
        subtask_points: ``(n, 2)`` completion points on the grid.
        descriptions: ``n`` descriptions (``None`` entries only in points-only data).
        trajectory: ``(N, max_points, 2)`` trajectory targets; rows past ``trajectory_length`` repeat
            the last point.
        trajectory_length: ``(N,)`` points in each trajectory target (1..max_points).
        actions: ``(N, K, 7)`` action chunks (rounded, padded).
        action_valid: ``(N,)`` real (unpadded) rows of each chunk.
        config: the settings used.
    """

    frames: NDArray[np.int64]
    count: NDArray[np.int64]
    first: NDArray[np.int64]
    subtask_points: NDArray[np.int64]
    descriptions: tuple[str | None, ...]
    trajectory: NDArray[np.int64]
    trajectory_length: NDArray[np.int64]
    actions: NDArray[np.float64]
    action_valid: NDArray[np.int64]
    config: LabelConfig

    def __len__(self) -> int:
        return int(self.frames.shape[0])

    def plans(self) -> list[Plan]:
        """The :class:`Plan` of every frame, for the configured variant."""
        variant = self.config.variant
        points = [Point(int(x), int(y)) for x, y in self.subtask_points.tolist()]
        descriptions = self.descriptions if variant == "full" else (None,) * len(points)
        subtasks = [Subtask(d, p) for d, p in zip(descriptions, points, strict=True)]
        counts = self.count.tolist()
        firsts = self.first.tolist()
        lengths = self.trajectory_length.tolist()
        trajectories = self.trajectory.tolist()
        chunks = self.actions.tolist() if self.config.text_actions else None
        out = []
        for i in range(len(counts)):
            trajectory = tuple(Point(x, y) for x, y in trajectories[i][: lengths[i]])
            actions = tuple(tuple(row) for row in chunks[i]) if chunks is not None else None
            if variant == "baseline":
                out.append(Plan(trajectory=trajectory, actions=actions))
            else:
                out.append(
                    Plan(
                        count=counts[i],
                        subtasks=tuple(subtasks[firsts[i] : firsts[i] + counts[i]]),
                        trajectory=trajectory,
                        actions=actions,
                    )
                )
        return out


def sample_frames(
    t: NDArray[np.int64], target: NDArray[np.int64], max_points: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Trajectory frames ``(N, max_points)`` from ``t`` to ``target`` (inclusive) and their counts ``(N,)``.

    Example:
        >>> frames, m = sample_frames(np.array([0, 8]), np.array([10, 9]), 5)
        >>> frames.tolist(), m.tolist()
        ([[0, 3, 5, 8, 10], [8, 9, 9, 9, 9]], [5, 2])
    """
    span = target - t
    m = np.minimum(max_points, span + 1)
    j = np.arange(max_points)[None, :]
    denom = np.maximum(m - 1, 1)[:, None]
    offsets = (2 * span[:, None] * j + denom) // (2 * denom)  # round(span * j / (m - 1)), half up
    frames = np.where(j < m[:, None], t[:, None] + offsets, target[:, None])
    return frames, m


def compute_labels(
    points: NDArray[np.int64],
    ends: Sequence[int] | NDArray[np.int64],
    descriptions: Sequence[str | None],
    actions: NDArray[np.float64],
    config: LabelConfig,
    *,
    trajectory_ends: Sequence[int] | NDArray[np.int64] | None = None,
    subtask_points: NDArray[np.int64] | None = None,
    frames: NDArray[np.int64] | None = None,
) -> FrameLabels:
    """Labels of every frame of one demonstration (see the module docstring).

    Args:
        points: ``(T, 2)`` discrete grid track.
        ends: completion frames of the subtasks, increasing.
        descriptions: one per subtask.
        actions: ``(T, 7)`` actions.
        config: label settings.
        trajectory_ends: where trajectories lead (default ``ends``; the baseline uses the last end).
        subtask_points: completion points (default ``points[ends]``; rewind data passes the forward ones).
        frames: source frame of each row (default ``0..T-1``).
    """
    points = np.asarray(points, dtype=np.int64)
    n_frames = len(points)
    ends_arr = np.asarray(ends, dtype=np.int64).reshape(-1)
    traj_ends = (
        ends_arr if trajectory_ends is None else np.asarray(trajectory_ends, dtype=np.int64).reshape(-1)
    )
    t = np.arange(n_frames, dtype=np.int64)
    first = np.searchsorted(ends_arr, t, side="left").astype(np.int64)
    count = len(ends_arr) - first
    k = np.searchsorted(traj_ends, t, side="left")
    padded_ends = np.append(traj_ends, n_frames - 1)
    target = padded_ends[np.minimum(k, len(traj_ends))]
    sampled, lengths = sample_frames(t, target, config.max_points)
    chunk_idx = t[:, None] + np.arange(config.chunk)[None, :]
    valid = chunk_idx < n_frames
    rounded = np.round(np.asarray(actions, dtype=np.float64), config.action_decimals)
    chunks = rounded[np.minimum(chunk_idx, n_frames - 1)]
    if config.pad == "hold":
        hold = np.zeros(7)
        hold[6] = rounded[-1, 6]
        chunks = np.where(valid[:, :, None], chunks, hold)
    return FrameLabels(
        frames=t if frames is None else np.asarray(frames, dtype=np.int64),
        count=count,
        first=first,
        subtask_points=points[ends_arr]
        if subtask_points is None
        else np.asarray(subtask_points, dtype=np.int64),
        descriptions=tuple(descriptions),
        trajectory=points[sampled],
        trajectory_length=lengths.astype(np.int64),
        actions=chunks,
        action_valid=valid.sum(axis=1).astype(np.int64),
        config=config,
    )
