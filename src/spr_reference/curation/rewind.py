"""Rewind data: a demonstration's first subtask played backwards, toward the initial position.

The frames from the first subtask's completion back to the start are taken in reverse order.
Reversed frame ``i`` shows source frame ``e - i`` (``e`` the first completion frame); its action
undoes the forward action that led into that frame: ``-a[e - i - 1]`` for translation and rotation
(the last reversed frame, the start, gets zero motion). The gripper command is *held open* by
default: the first subtask is the approach to the first grasp, so the forward commands there were
open anyway except at the closing frame itself, and a rewind is triggered after a failure, when the
robot should let go of what it holds rather than re-grasp on the way back (the harness's expert
opens the gripper on the rewind instruction too). ``gripper="reverse"`` keeps the forward command
of each frame shown; ``"hold"`` holds the last forward command (the one into the completion frame).

The reversal is the core's :func:`progress_monitor.reverse_motion`, the same one
:class:`progress_monitor.ReverseReplay` backs a robot out with: the same delta dimensions negated,
the same gripper modes (:data:`progress_monitor.GripperReplay`), the same open value.

Labels come from the same label code: the trajectory leads to the last reversed frame (the initial
position); count and remaining subtasks are those of the forward frames shown (every subtask is
still ahead there).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Final, get_args

import numpy as np
from numpy.typing import NDArray

from progress_monitor import GRIPPER_INDEX, GRIPPER_OPEN, REWIND_INSTRUCTION, GripperReplay, reverse_motion
from spr_reference.curation.labels import FrameLabels, LabelConfig, compute_labels

__all__ = ["RewindDataConfig", "reverse_actions", "rewind_labels"]

_GRIPPER_MODES: Final = get_args(GripperReplay)


@dataclass(frozen=True, slots=True)
class RewindDataConfig:
    """How rewind data is made.

    Args:
        instruction: the rewind instruction.
        gripper: ``"open"`` (``open_value`` throughout), ``"reverse"`` (each frame's forward
            command) or ``"hold"`` (the last forward command), the core's :data:`GripperReplay`.
        open_value: the gripper command that opens (``-1`` in robosuite).

    Example:
        >>> RewindDataConfig().instruction
        'return to initial position'
    """

    instruction: str = REWIND_INSTRUCTION
    gripper: GripperReplay = "open"
    open_value: float = GRIPPER_OPEN

    def __post_init__(self) -> None:
        if self.gripper not in _GRIPPER_MODES:
            modes = ", ".join(map(repr, _GRIPPER_MODES))
            raise ValueError(f"gripper must be one of {modes}, actual value: {self.gripper!r}")


def reverse_actions(actions: NDArray[np.float64], end: int, config: RewindDataConfig) -> NDArray[np.float64]:
    """The ``(end + 1, 7)`` actions of frames ``end, end - 1, ..., 0`` played backwards.

    Example:
        >>> a = np.c_[np.arange(3.0)[:, None].repeat(6, 1), [1.0, 1.0, 1.0]]
        >>> reverse_actions(a, 2, RewindDataConfig())[:, [0, 6]].tolist()
        [[-1.0, -1.0], [-0.0, -1.0], [0.0, -1.0]]
    """
    actions = np.asarray(actions, dtype=np.float64)
    out = np.zeros((end + 1, 7))
    if end > 0:  # reversed frame i undoes a[end - i - 1], the move into the frame it shows
        out[:-1] = reverse_motion(actions[:end], gripper=config.gripper, open_value=config.open_value)
    g = GRIPPER_INDEX
    if config.gripper == "open":
        out[:, g] = config.open_value
    elif config.gripper == "reverse":
        out[:, g] = actions[end::-1, g]  # the forward command of the frame shown
    else:  # "hold": the last forward command, the start frame included
        out[:, g] = actions[max(end - 1, 0), g]
    return out


def rewind_labels(
    points: NDArray[np.int64],
    ends: NDArray[np.int64],
    descriptions: tuple[str | None, ...],
    actions: NDArray[np.float64],
    label_config: LabelConfig,
    config: RewindDataConfig,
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
