"""Writing a :class:`~progress_monitor.Plan` as canonical SPR answer text.

The output is what an SPR checkpoint writes, with fixed separators, so that
``parse_plan(format_plan(plan)) == plan`` for every plan with at least one field. The grammar is in
``docs/format.md``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Final

from progress_monitor._plan import DEPTH_MAX, Plan, Point, Subtask

__all__ = ["format_plan"]

_DEPTH_PHRASE: Final = "The depth map of the first image is"
_COUNT_PHRASE: Final = "The number of subtasks is"
_GOALS_PHRASE: Final = "The subtask goals are:"
_POSITIONS_PHRASE: Final = "The positions of subtask goals are"
_TRAJECTORY_PHRASE: Final = "The trajectory of the end effector in the first image is"
_ACTIONS_PHRASE: Final = (
    "Based on these information, along with other images from different camera views as "
    "additional information, the action that the robot should take is"
)

_DEPTH_TOKENS: Final = tuple(f"<DEPTH_{k}>" for k in range(DEPTH_MAX + 1))


def format_plan(plan: Plan) -> str:
    """The canonical SPR answer text of ``plan``: one sentence per present field, in model order.

    Fields that are ``None`` are left out; ``Plan()`` gives ``""``. Subtasks with descriptions are
    written ``A at [x, y].``, ``A at [x, y] and B at [x, y].`` or ``A at [x, y], B at [x, y] and
    C at [x, y].``; subtasks without descriptions, and an empty subtask list, use the points-only
    sentence ``The positions of subtask goals are [[x, y], ...].`` Floats are written with
    ``repr``, so they read back exactly.

    Args:
        plan: the plan to write.

    Returns:
        The answer text; sentences are separated by single spaces.

    Raises:
        TypeError: ``plan`` is not a :class:`~progress_monitor.Plan`.

    Example:
        >>> from progress_monitor._plan import Plan, Point, Subtask
        >>> format_plan(Plan(count=1, subtasks=(Subtask("open the drawer", Point(10, 20)),)))
        'The number of subtasks is 1. The subtask goals are: open the drawer at [10, 20].'
    """
    if not isinstance(plan, Plan):
        raise TypeError(f"format_plan needs a Plan, actual type: {type(plan).__name__}")
    sentences: list[str] = []
    if plan.depth is not None:
        tokens = "".join([_DEPTH_TOKENS[code] for code in plan.depth])
        sentences.append(f"{_DEPTH_PHRASE} <DEPTH_START>{tokens}<DEPTH_END>.")
    if plan.count is not None:
        sentences.append(f"{_COUNT_PHRASE} {plan.count}.")
    if plan.subtasks is not None:
        sentences.append(_subtasks_sentence(plan.subtasks))
    if plan.trajectory is not None:
        sentences.append(f"{_TRAJECTORY_PHRASE} {_points(plan.trajectory)}.")
    if plan.actions is not None:
        rows = ", ".join(["[" + ", ".join(map(repr, row)) + "]" for row in plan.actions])
        sentences.append(f"{_ACTIONS_PHRASE} [{rows}].")
    return " ".join(sentences)


def _points(points: Iterable[Point]) -> str:
    return "[" + ", ".join([f"[{p.x}, {p.y}]" for p in points]) + "]"


def _subtasks_sentence(subtasks: tuple[Subtask, ...]) -> str:
    if not subtasks or subtasks[0].description is None:
        return f"{_POSITIONS_PHRASE} {_points(s.point for s in subtasks)}."
    goals = [f"{s.description} at [{s.point.x}, {s.point.y}]" for s in subtasks]
    listed = goals[0] if len(goals) == 1 else ", ".join(goals[:-1]) + " and " + goals[-1]
    return f"{_GOALS_PHRASE} {listed}."
