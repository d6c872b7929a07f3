"""Hypothesis strategies for plans, answer texts and query sequences (needs ``hypothesis``).

- :func:`plans`: every kind of valid :class:`Plan` (``min_fields=1`` for those ``format_plan`` can
  write as a non-empty answer).
- :func:`descriptions`: subtask descriptions full of commas, periods, brackets, ``and``/``at`` words
  and even field phrases, all accepted by ``description_problem``.
- :func:`answer_texts`: texts built from fragments of valid answers, spliced and cut, for
  "never raises anything but PlanParseError" properties.
- :data:`WHITESPACE` and :func:`whitespace_runs`: every character ``str.isspace()`` accepts (the
  parser's ``\\s``), U+001C-U+001F and U+2028 included, which ``float()`` does not all strip.
- :func:`count_sequences`, :func:`trajectory_sequences`, :func:`answer_sequences`: what a monitor
  reads over an episode, gaps (``None``) included.
- :func:`progress_plans` and :func:`regression_plans`: episodes that make progress, and episodes
  whose count rises and stays, for the properties of :mod:`progress_monitor.testing`.
"""

from __future__ import annotations

import sys

from progress_monitor._extras import install_hint

try:
    from hypothesis import strategies as st
except ImportError:  # pragma: no cover - exercised in a subprocess test
    raise ImportError(f"progress_monitor.testing needs hypothesis: {install_hint('testing')}") from None

from progress_monitor._formatter import format_plan
from progress_monitor._plan import (
    COORD_MAX,
    DEPTH_MAX,
    MAX_COUNT,
    MAX_TRAJECTORY_POINTS,
    Plan,
    Point,
    Subtask,
    description_problem,
)

__all__ = [
    "FRAGMENTS",
    "WHITESPACE",
    "action_chunks",
    "answer_sequences",
    "answer_texts",
    "count_sequences",
    "descriptions",
    "plans",
    "points",
    "progress_plans",
    "regression_plans",
    "trajectory_sequences",
    "whitespace_runs",
]

WHITESPACE = tuple(c for c in map(chr, range(sys.maxunicode + 1)) if c.isspace())
"""Every whitespace character of ``str.isspace()`` (29 in Python 3.11), in code point order."""

_WORDS = (
    "pick", "up", "the", "black", "bowl", "plate", "drawer", "at", "At", "AT", "and", "And",
    "flat", "andrew", "cup.", "plate,", "(left)", "1.5", "[x]", "[1, 2, 3]", "[1.5, 2]", "[+1, 2]",
    "[", "]", "[3,", "4]", ",", ".", ";", ":", "'", '"', "is", "é", "日本", "🙂",
    "the trajectory of the end effector is", "The number of subtasks is 3",
    "The subtask goals are:", "<DEPTH_START>", "<DEPTH_END>", "<DEPTH_5>",
    "the action that the robot should take is", "The positions of subtask goals are",
)  # fmt: skip

FRAGMENTS = (
    "The depth map of the first image is ", "<DEPTH_START>", "<DEPTH_0>", "<DEPTH_127>",
    "<DEPTH_128>", "<depth_3>", "<DEPTH_END>", "The number of subtasks is ", "the number of "
    "remaining subtasks is ", "2", "-1", "65", "9" * 30, ".", ". ", ", ", " and ", ", and ",
    "; ", " at ", "The subtask goals are: ", "The positions of subtask goals are ",
    "pick up the bowl", "place it, then.", "[", "]", "[1, 2]", "[[1, 2], [3, 4]]", "[256, 0]",
    "[[", "]]", "The trajectory of the end effector in the first image is ",
    "The trajectory of the end effector is ", "the action that the robot should take is ",
    "[[0.1, -0.2, 1e-5]]", "nan", "inf", "1e999", "'ä'", '"x"', "ÄĢ", "'", " ", "\n", "\t",
    "[[1,\x1c2]]", "[\x1f1\u2028,\x852]", "[" * 1500, *WHITESPACE,
)  # fmt: skip


def whitespace_runs() -> st.SearchStrategy[str]:
    """Non-empty runs of whitespace, drawn from every character ``str.isspace()`` accepts."""
    return st.text(st.sampled_from(WHITESPACE), min_size=1, max_size=4)


def points() -> st.SearchStrategy[Point]:
    """Any image point."""
    coords = st.integers(0, COORD_MAX)
    return st.builds(Point, coords, coords)


def descriptions() -> st.SearchStrategy[str]:
    """Descriptions ``description_problem`` accepts, many of them hard to split."""
    spaced = st.lists(st.sampled_from(_WORDS), min_size=1, max_size=10).map(" ".join)
    glued = st.lists(st.sampled_from(_WORDS), min_size=1, max_size=6).map("".join)
    unicode = st.text(st.characters(codec="utf-8"), min_size=1, max_size=30)
    raw = st.one_of(spaced, glued, unicode).map(lambda d: " ".join(d.split()))
    return raw.filter(lambda d: description_problem(d) is None)


def action_chunks() -> st.SearchStrategy[tuple[tuple[float, ...], ...]]:
    """Action chunks: up to 9 rows of one width (0 to 8) of finite floats."""
    values = st.floats(allow_nan=False, allow_infinity=False)
    return st.integers(0, 8).flatmap(
        lambda width: st.lists(st.lists(values, min_size=width, max_size=width).map(tuple), max_size=9).map(
            tuple
        )
    )


def _subtasks() -> st.SearchStrategy[tuple[Subtask, ...]]:
    described = st.lists(st.builds(Subtask, descriptions(), points()), max_size=5)
    points_only = st.lists(st.builds(Subtask, st.none(), points()), max_size=5)
    return st.one_of(described, points_only).map(tuple)


def plans(min_fields: int = 0) -> st.SearchStrategy[Plan]:
    """Valid plans; ``min_fields=1`` excludes ``Plan()``, whose text is empty."""
    trajectory = st.one_of(
        st.lists(points(), max_size=5), st.lists(points(), max_size=MAX_TRAJECTORY_POINTS)
    ).map(tuple)
    strategy = st.builds(
        Plan,
        count=st.none() | st.integers(0, MAX_COUNT),
        subtasks=st.none() | _subtasks(),
        trajectory=st.none() | trajectory,
        depth=st.none() | st.lists(st.integers(0, DEPTH_MAX), max_size=120).map(tuple),
        actions=st.none() | action_chunks(),
    )
    return strategy.filter(lambda plan: len(plan.present) >= min_fields)


@st.composite
def _spliced(draw: st.DrawFn) -> str:
    text = format_plan(draw(plans(min_fields=1)))
    for _ in range(draw(st.integers(0, 4))):
        cut = draw(st.integers(0, len(text)))
        end = draw(st.integers(cut, min(len(text), cut + 20)))
        insert = draw(st.sampled_from(FRAGMENTS) | st.text(max_size=3) | whitespace_runs())
        text = text[:cut] + insert + text[end:]
    return text


def answer_texts() -> st.SearchStrategy[str]:
    """Texts near valid answers: formatted plans with pieces cut or spliced in, fragment soups."""
    pieces = st.sampled_from(FRAGMENTS) | st.text(max_size=4) | whitespace_runs()
    soup = st.lists(pieces, max_size=40).map("".join)
    return st.one_of(_spliced(), soup)


def count_sequences(
    *, max_count: int = 8, max_size: int = 60, gaps: bool = True
) -> st.SearchStrategy[list[int | None]]:
    """Remaining-subtask counts over an episode (``None``: a query without a count)."""
    count = st.integers(0, max_count)
    return st.lists(st.one_of(st.none(), count) if gaps else count, max_size=max_size)


def trajectory_sequences(
    *, points_per_trajectory: int = 2, max_size: int = 60, spread: int = 4
) -> st.SearchStrategy[list[tuple[Point, ...]]]:
    """Planned trajectories over an episode, near one another (within ``spread`` px), so that
    tolerances and windows matter."""
    coord = st.integers(100, 100 + spread)
    trajectory = st.lists(st.builds(Point, coord, coord), min_size=1, max_size=points_per_trajectory)
    return st.lists(trajectory.map(tuple), max_size=max_size)


def answer_sequences(*, max_count: int = 4, max_size: int = 50) -> st.SearchStrategy[list[Plan | None]]:
    """Whatever a monitor may read over an episode: plans with or without a count, a trajectory
    (from a few that repeat), a count confidence or a gripper opening (closed on nothing, on an
    object, open), and failed queries (``None``)."""
    trajectories = st.sampled_from([(Point(1, 1),), (Point(1, 2),), (Point(1, 1), Point(3, 3))])
    plan = st.builds(
        Plan,
        count=st.none() | st.integers(0, max_count),
        trajectory=st.none() | trajectories,
        count_confidence=st.none() | st.sampled_from([0.05, 0.3, 0.6, 1.0]),
        gripper_opening=st.none() | st.sampled_from([0.002, 0.04, 0.078]),
    )
    return st.lists(st.none() | plan, max_size=max_size)


def _moving(t: int, move: int) -> tuple[Point, ...]:
    # Consecutive queries differ by `move` px in x (every window of 2+ spreads at least that much).
    period = max(2, 200 // move)
    x = 10 + move * (t % period)
    return (Point(x, 120), Point(min(255, x + 20), 60))


@st.composite
def progress_plans(
    draw: st.DrawFn,
    *,
    max_plateau: int | None = None,
    max_queries: int = 60,
    min_move: int = 1,
    max_decrease: int = 1,
    max_count: int = 6,
    confidence: float | None = 1.0,
) -> list[Plan | None]:
    """An episode that makes progress: the count never rises, falls by one at a time (never, with
    ``max_decrease=0``), reaching a new low at least every ``max_plateau`` queries; the planned
    trajectory moves ``min_move`` px or more each query; the count confidence is ``confidence``.
    Failed queries (``None``) appear now and then.
    """
    if max_decrease < 0 or min_move < 1 or max_queries < 0:
        raise ValueError("progress_plans needs max_decrease >= 0, min_move >= 1 and max_queries >= 0")
    count = draw(st.integers(0, max_count))
    longest = max_queries if max_plateau is None else max_plateau
    plans: list[Plan | None] = []
    at_count = readings = 0
    for _ in range(draw(st.integers(0, max_queries))):
        if draw(st.integers(0, 9)) == 0:
            plans.append(None)
            continue
        if at_count >= longest or (at_count and draw(st.booleans()) and draw(st.booleans())):
            if max_decrease == 0 or count == 0:
                break  # no lower count to go to: the episode ends here
            count, at_count = count - 1, 0
        at_count += 1
        trajectory = _moving(readings, min_move)
        readings += 1
        plans.append(Plan(count=count, trajectory=trajectory, count_confidence=confidence))
    return plans


@st.composite
def regression_plans(
    draw: st.DrawFn,
    *,
    settle: int,
    within: int,
    rise: int = 1,
    min_move: int = 1,
    max_count: int = 6,
    confidence: float | None = 1.0,
) -> tuple[list[Plan | None], int]:
    """An episode whose count rises by ``rise`` and stays, and the index of the rise.

    ``settle`` queries at one count come first (a count detector's window fills with it), then the
    raised count for ``within`` queries or more; the trajectory keeps moving (``min_move``).
    """
    count = draw(st.integers(0, max_count))
    before = draw(st.integers(settle, settle + 3))
    after = draw(st.integers(within, within + 3))
    counts = [count] * before + [min(count + rise, 64)] * after
    plans: list[Plan | None] = [
        Plan(count=c, trajectory=_moving(t, min_move), count_confidence=confidence)
        for t, c in enumerate(counts)
    ]
    return plans, before
