"""Re-grasps: a failed attempt at a subtask, then the attempt that completed it.

Demonstrations often re-grasp: the gripper closes on nothing, or the object slips out of the
hand, or it is put down in the wrong place, and the operator opens the gripper and tries again.
The gripper then gives more grasp/release segments than the task's goals. A failed attempt is
*the same subtask* as the attempt that completes it, and its frames are exactly the progress
regressions a progress-aware model must learn: while the attempt holds the object the subtask
counts as done, and at the frame the object is lost it is ahead again (the count rises back).

:class:`RegraspSegmenter` finds the failed attempts and merges each into the subtask that
completes afterwards, as a :class:`~spr_reference.curation.segmentation.Retry` of that segment:

- **which attempts failed**: a grasp followed by a release is an *attempt*. With a single goal,
  all but the last attempts failed (the task says one grasp and one release). With several
  goals, the attempts whose gripper emptied before the release (the finger gap fell below
  ``empty_width``) failed; when that does not account for every extra segment the demo stays
  ambiguous and the segments are left as they are (the describer then refuses the demo).
- **when the object was lost** (``Retry.regress``): with the finger gap, the first frame after
  the close where the gap falls below ``empty_width``; if that happens within ``settle`` frames
  of the close, the gripper never held anything and the subtask never counted as done (regress
  is the frame after the close). Without a gap below the threshold (or without the signal), the
  object was lost when the gripper opened.

:func:`labels_with_retries` then labels each frame with the subtasks as seen from that frame:
a subtask completes at the attempt still in play (the first whose regress frame is later), so
the count falls at the failed attempt's close and rises at its regress frame.

Example:
    >>> import numpy as np
    >>> from spr_reference.curation.episode import DemoEpisode, GoalSpec, TaskStructure
    >>> grip = [-1] * 10 + [1] * 10 + [-1] * 10 + [1] * 10 + [-1] * 10
    >>> ep = DemoEpisode("d", "put the bowl on the plate", np.c_[np.zeros((50, 6)), grip],
    ...              task=TaskStructure((GoalSpec("on", "bowl", "plate"),)))
    >>> [(s.kind, s.end, s.retries) for s in RegraspSegmenter().segment(ep)]
    [('grasp', 30, (Retry(end=10, regress=20),)), ('release', 40, ())]
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from spr_reference.curation.descriptions import expected_subtasks
from spr_reference.curation.episode import DemoEpisode
from spr_reference.curation.labels import FrameLabels, LabelConfig, compute_labels
from spr_reference.curation.segmentation import GripperSegmenter, Retry, Segment, Segmenter

__all__ = ["RegraspSegmenter", "attempt_ends", "initial_ends", "labels_with_retries", "retry_boundaries"]


@dataclass(frozen=True, slots=True)
class RegraspSegmenter:
    """Gripper segmentation that folds failed grasp attempts into the subtask they retry.

    Acts only when the base segmentation has more grasp/release segments than the task's goals
    give (see the module docstring); otherwise the base segments come back unchanged.

    Args:
        base: the segmentation to refine (default: debounced gripper transitions).
        empty_width: finger gap in metres below which the gripper holds nothing (in the harness a
            Panda closed on nothing reaches 1.5 mm; a rim grasp of LIBERO's black bowl holds 4-8 mm).
        settle: frames after a close within which an empty gap means the gripper never held.

    Example:
        >>> RegraspSegmenter().empty_width
        0.0025
    """

    base: Segmenter = field(default_factory=GripperSegmenter)
    empty_width: float = 0.0025
    settle: int = 25

    def __post_init__(self) -> None:
        if not self.empty_width > 0:
            raise ValueError(f"empty_width must be > 0, actual value: {self.empty_width}")
        if self.settle < 0:
            raise ValueError(f"settle must be >= 0, actual value: {self.settle}")

    def segment(self, episode: DemoEpisode) -> tuple[Segment, ...]:
        """The subtasks of ``episode``, failed attempts folded in as retries."""
        segments = tuple(self.base.segment(episode))
        if episode.task is None or not episode.task.goals:
            return segments
        expected = len(expected_subtasks(episode.task.goals))
        extra = len(segments) - expected
        kinds = {s.kind for s in segments}
        if extra <= 0 or extra % 2 or not kinds <= {"grasp", "release", "hold"}:
            return segments
        attempts = [
            i
            for i in range(len(segments) - 1)
            if segments[i].kind == "grasp" and segments[i + 1].kind == "release"
        ]
        lost = {i: self._lost_at(episode, segments[i].end, segments[i + 1].end) for i in attempts}
        if len(episode.task.goals) == 1:
            failed = attempts[: extra // 2]
        else:
            failed = [i for i in attempts if lost[i][1]]
        if len(failed) != extra // 2:
            return segments
        merged = _merge(segments, failed, {i: frame for i, (frame, _) in lost.items()})
        return segments if merged is None else merged

    def _lost_at(self, episode: DemoEpisode, close: int, open_: int) -> tuple[int, bool]:
        """The regress frame of the attempt closing at ``close`` and opening at ``open_``, and
        whether the finger gap showed the gripper empty before it opened."""
        width = episode.gripper_width
        empty = np.zeros(0, dtype=np.int64)
        if width is not None:
            empty = np.flatnonzero(width[close + 1 : open_ + 1] < self.empty_width)
        if empty.size == 0:
            return open_, False
        first = close + 1 + int(empty[0])
        return (close + 1 if first - close <= self.settle else first), True


def _merge(
    segments: tuple[Segment, ...], failed: list[int], lost: dict[int, int]
) -> tuple[Segment, ...] | None:
    """Fold each failed attempt (grasp ``i``, release ``i + 1``) into the segment after it."""
    failed_set = set(failed)
    out: list[Segment] = []
    start: int | None = None
    retries: tuple[Retry, ...] = ()
    i = 0
    while i < len(segments):
        seg = segments[i]
        if i in failed_set:
            start = seg.start if start is None else start
            retries = (*retries, *seg.retries, Retry(seg.end, lost[i]))
            i += 2
            continue
        if start is not None:
            seg = replace(seg, start=start, retries=(*retries, *seg.retries))
            start, retries = None, ()
        out.append(seg)
        i += 1
    return None if start is not None else tuple(out)


def attempt_ends(segments: tuple[Segment, ...]) -> list[tuple[int, NDArray[np.int64]]]:
    """The completion frames as seen from each epoch: ``(first frame, ends)`` in time order.

    An epoch starts at frame 0 and at each retry's regress frame; in it, a subtask completes at
    its first attempt whose regress frame is later than the epoch's start (else at its end).

    Example:
        >>> segs = (Segment(0, 30, kind="grasp", retries=(Retry(10, 20),)), Segment(31, 40))
        >>> [(t, e.tolist()) for t, e in attempt_ends(segs)]
        [(0, [10, 40]), (20, [30, 40])]
    """
    starts = sorted({0, *(r.regress for s in segments for r in s.retries)})
    out = []
    for t0 in starts:
        ends = [next((r.end for r in s.retries if r.regress > t0), s.end) for s in segments]
        out.append((t0, np.asarray(ends, dtype=np.int64)))
    return out


def initial_ends(segments: tuple[Segment, ...]) -> NDArray[np.int64]:
    """The completion frames as seen from frame 0 (a subtask's first attempt)."""
    return attempt_ends(segments)[0][1]


def retry_boundaries(segments: tuple[Segment, ...]) -> NDArray[np.int64]:
    """Every completion frame, the failed attempts' included, sorted (smoothing part ends)."""
    frames = {s.end for s in segments} | {r.end for s in segments for r in s.retries}
    return np.asarray(sorted(frames), dtype=np.int64)


def labels_with_retries(
    points: NDArray[np.int64],
    segments: tuple[Segment, ...],
    actions: NDArray[np.float64],
    config: LabelConfig,
    *,
    baseline: bool = False,
) -> FrameLabels:
    """Forward labels of a demo with retries: each epoch labelled with its own completion frames.

    The subtask list is stored once per epoch (``FrameLabels.first`` points into it), so a frame
    lists exactly the subtasks still ahead of it. Without retries this equals
    :func:`~spr_reference.curation.labels.compute_labels` with the segments' ends.

    Args:
        points: ``(T, 2)`` discrete grid track.
        segments: the segments, with descriptions and retries.
        actions: ``(T, 7)`` actions.
        config: label settings.
        baseline: trajectories lead to the last completion (the MolmoAct-style variant).
    """
    descriptions = tuple(s.description for s in segments)
    epochs = attempt_ends(segments)
    bounds = [t0 for t0, _ in epochs[1:]] + [len(points)]
    parts: list[FrameLabels] = []
    for (t0, ends), t1 in zip(epochs, bounds, strict=True):
        labels = compute_labels(
            points, ends, descriptions, actions, config, trajectory_ends=ends[-1:] if baseline else ends
        )
        parts.append(_rows(labels, slice(t0, t1)))
    offsets = np.cumsum([0] + [len(p.subtask_points) for p in parts[:-1]])
    return FrameLabels(
        frames=np.concatenate([p.frames for p in parts]),
        count=np.concatenate([p.count for p in parts]),
        first=np.concatenate([p.first + off for p, off in zip(parts, offsets, strict=True)]),
        subtask_points=np.concatenate([p.subtask_points for p in parts]),
        descriptions=sum((p.descriptions for p in parts), ()),
        trajectory=np.concatenate([p.trajectory for p in parts]),
        trajectory_length=np.concatenate([p.trajectory_length for p in parts]),
        actions=np.concatenate([p.actions for p in parts]),
        action_valid=np.concatenate([p.action_valid for p in parts]),
        config=config,
    )


def _rows(labels: FrameLabels, rows: slice) -> FrameLabels:
    return replace(
        labels,
        frames=labels.frames[rows],
        count=labels.count[rows],
        first=labels.first[rows],
        trajectory=labels.trajectory[rows],
        trajectory_length=labels.trajectory_length[rows],
        actions=labels.actions[rows],
        action_valid=labels.action_valid[rows],
    )
