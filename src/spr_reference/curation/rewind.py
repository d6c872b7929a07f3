"""Rewind data: a demonstration's first subtask played backwards, toward the initial position.

The frames from the first subtask's completion back to the start are taken in reverse order.
Reversed frame ``i`` shows source frame ``e - i`` (``e`` the first completion frame); its action
undoes the forward action that led into that frame: ``-a[e - i - 1]`` for translation and rotation
(the last reversed frame, the start, gets zero motion). The gripper command is *held open* by
default: the first subtask is the approach to the first grasp, so the forward commands there were
open anyway except at the closing frame itself, and a rewind is triggered after a failure, when the
robot should let go of what it holds rather than re-grasp on the way back (the harness's expert
opens the gripper on the rewind instruction too). ``gripper="reverse"`` keeps the reversed
forward commands instead.

Labels come from the same label code: the trajectory leads to the last reversed frame (the initial
position); count and remaining subtasks are those of the forward frames shown (every subtask is
still ahead there).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from progress_monitor import REWIND_INSTRUCTION
from spr_reference.curation.labels import FrameLabels, LabelConfig, compute_labels

__all__ = ["RewindConfig", "reverse_actions", "rewind_labels"]


@dataclass(frozen=True, slots=True)
class RewindConfig:
    """How rewind data is made.

    Args:
        instruction: the rewind instruction.
        gripper: ``"open"`` (hold ``open_value``) or ``"reverse"`` (the reversed forward commands).
        open_value: the gripper command that opens (``-1`` in robosuite).

    Example:
        >>> RewindConfig().instruction
        'return to initial position'
    """

    instruction: str = REWIND_INSTRUCTION
    gripper: Literal["open", "reverse"] = "open"
    open_value: float = -1.0

    def __post_init__(self) -> None:
        if self.gripper not in ("open", "reverse"):
            raise ValueError(f"gripper must be 'open' or 'reverse', actual value: {self.gripper!r}")


def reverse_actions(actions: NDArray[np.float64], end: int, config: RewindConfig) -> NDArray[np.float64]:
    """The ``(end + 1, 7)`` actions of frames ``end, end - 1, ..., 0`` played backwards.

    Example:
        >>> a = np.c_[np.arange(3.0)[:, None].repeat(6, 1), [1.0, 1.0, 1.0]]
        >>> reverse_actions(a, 2, RewindConfig())[:, [0, 6]].tolist()
        [[-1.0, -1.0], [-0.0, -1.0], [0.0, -1.0]]
    """
    actions = np.asarray(actions, dtype=np.float64)
    source = np.arange(end, -1, -1)
    out = np.zeros((end + 1, 7))
    out[:-1, :6] = -actions[source[:-1] - 1, :6]
    if config.gripper == "open":
        out[:, 6] = config.open_value
    else:
        out[:, 6] = actions[source, 6]
    return out


def rewind_labels(
    points: NDArray[np.int64],
    ends: NDArray[np.int64],
    descriptions: tuple[str | None, ...],
    actions: NDArray[np.float64],
    label_config: LabelConfig,
    config: RewindConfig,
) -> FrameLabels | None:
    """Labels of the rewind frames of one demonstration, or ``None`` if it has no subtask."""
    ends = np.asarray(ends, dtype=np.int64)
    if len(ends) == 0:
        return None
    end = int(ends[0])
    source = np.arange(end, -1, -1, dtype=np.int64)
    labels = compute_labels(
        points[source],
        [],
        (),
        reverse_actions(actions, end, config),
        label_config,
        trajectory_ends=[end],
        subtask_points=points[ends],
        frames=source,
    )
    n = len(source)
    return replace(
        labels,
        count=np.full(n, len(ends), dtype=np.int64),
        first=np.zeros(n, dtype=np.int64),
        descriptions=descriptions,
    )
