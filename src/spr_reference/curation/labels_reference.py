"""A plain per-frame implementation of :mod:`spr_reference.curation.labels`, for tests and benchmarks.

It follows the rules literally, one frame at a time, with Python integers; the vectorised
:func:`~spr_reference.curation.labels.compute_labels` must agree with it on every input.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from progress_monitor import Plan, Point, Subtask
from spr_reference.curation.labels import LabelConfig

__all__ = ["reference_frame_labels", "reference_plans"]


def reference_frame_labels(
    points: NDArray[np.int64],
    ends: Sequence[int],
    actions: NDArray[np.float64],
    config: LabelConfig,
    t: int,
    trajectory_ends: Sequence[int] | None = None,
) -> tuple[int, int, list[tuple[int, int]], list[list[float]], int]:
    """``(count, first, trajectory, chunk, action_valid)`` of frame ``t``, computed directly."""
    n_frames = len(points)
    ends = [int(e) for e in ends]
    traj_ends = ends if trajectory_ends is None else [int(e) for e in trajectory_ends]
    remaining = [k for k, e in enumerate(ends) if e >= t]
    first = remaining[0] if remaining else len(ends)
    target = next((e for e in traj_ends if e >= t), n_frames - 1)
    span = target - t
    m = min(config.max_points, span + 1)
    trajectory = []
    for j in range(m):
        offset = 0 if m == 1 else (2 * span * j + (m - 1)) // (2 * (m - 1))
        x, y = points[t + offset]
        trajectory.append((int(x), int(y)))
    chunk = []
    valid = 0
    for i in range(config.chunk):
        if t + i < n_frames:
            chunk.append([round(float(v), config.action_decimals) for v in actions[t + i]])
            valid += 1
        elif config.pad == "hold":
            chunk.append([0.0] * 6 + [round(float(actions[-1][6]), config.action_decimals)])
        else:
            chunk.append([round(float(v), config.action_decimals) for v in actions[-1]])
    return len(remaining), first, trajectory, chunk, valid


def reference_plans(
    points: NDArray[np.int64],
    ends: Sequence[int],
    descriptions: Sequence[str | None],
    actions: NDArray[np.float64],
    config: LabelConfig,
    trajectory_ends: Sequence[int] | None = None,
) -> list[Plan]:
    """The plan of every frame, one at a time."""
    plans = []
    for t in range(len(points)):
        count, first, trajectory, chunk, _ = reference_frame_labels(
            points, ends, actions, config, t, trajectory_ends
        )
        traj = tuple(Point(x, y) for x, y in trajectory)
        acts = tuple(tuple(row) for row in chunk) if config.text_actions else None
        if config.variant == "baseline":
            plans.append(Plan(trajectory=traj, actions=acts))
            continue
        subtasks = tuple(
            Subtask(descriptions[k] if config.variant == "full" else None, Point(*map(int, points[ends[k]])))
            for k in range(first, len(ends))
        )
        plans.append(Plan(count=count, subtasks=subtasks, trajectory=traj, actions=acts))
    return plans
