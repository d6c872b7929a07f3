"""Hypothesis strategies for plans and answer texts, shared by the parser, formatter and monitor tests.

- :func:`plans`: every kind of valid :class:`Plan` (``min_fields=1`` for those ``format_plan`` can
  write as a non-empty answer).
- :func:`descriptions`: subtask descriptions full of commas, periods, brackets, ``and``/``at`` words
  and even field phrases, all accepted by ``description_problem``.
- :func:`answer_texts`: texts built from fragments of valid answers, spliced and cut, for
  "never raises anything but PlanParseError" properties.
"""

from __future__ import annotations

from hypothesis import strategies as st

from progress_monitor.formatter import format_plan
from progress_monitor.plan import (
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
    "action_chunks",
    "answer_texts",
    "descriptions",
    "plans",
    "points",
]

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
)  # fmt: skip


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
        insert = draw(st.sampled_from(FRAGMENTS) | st.text(max_size=3))
        text = text[:cut] + insert + text[end:]
    return text


def answer_texts() -> st.SearchStrategy[str]:
    """Texts near valid answers: formatted plans with pieces cut or spliced in, fragment soups."""
    soup = st.lists(st.sampled_from(FRAGMENTS) | st.text(max_size=4), max_size=40).map("".join)
    return st.one_of(_spliced(), soup)
