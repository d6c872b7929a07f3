"""format_plan: the exact canonical text, and the round trip through parse_plan for every plan."""

from __future__ import annotations

import re

import pytest
from hypothesis import given

from progress_monitor._errors import PlanError
from progress_monitor._formatter import format_plan
from progress_monitor._parser import MAX_TEXT_LENGTH, parse_plan
from progress_monitor._plan import Plan, Point, Subtask
from strategies import plans

ACTION_PREFIX = (
    "Based on these information, along with other images from different camera views as "
    "additional information, the action that the robot should take is"
)


def goals(*names: str) -> tuple[Subtask, ...]:
    return tuple(Subtask(name, Point(i, 2 * i)) for i, name in enumerate(names, start=1))


@pytest.mark.parametrize(
    ("plan", "text"),
    [
        (Plan(), ""),
        (Plan(count=0), "The number of subtasks is 0."),
        (Plan(count=0, subtasks=()), "The number of subtasks is 0. The positions of subtask goals are []."),
        (Plan(subtasks=goals("a")), "The subtask goals are: a at [1, 2]."),
        (Plan(subtasks=goals("a", "b")), "The subtask goals are: a at [1, 2] and b at [2, 4]."),
        (
            Plan(subtasks=goals("a", "b", "c")),
            "The subtask goals are: a at [1, 2], b at [2, 4] and c at [3, 6].",
        ),
        (
            Plan(subtasks=goals("a, b.", "[c]", "d and e", "look at")),
            "The subtask goals are: a, b. at [1, 2], [c] at [2, 4], d and e at [3, 6] and look at at [4, 8].",
        ),
        (
            Plan(subtasks=(Subtask(None, Point(82, 146)), Subtask(None, Point(178, 89)))),
            "The positions of subtask goals are [[82, 146], [178, 89]].",
        ),
        (Plan(trajectory=()), "The trajectory of the end effector in the first image is []."),
        (
            Plan(trajectory=(Point(128, 68), Point(92, 109))),
            "The trajectory of the end effector in the first image is [[128, 68], [92, 109]].",
        ),
        (Plan(depth=()), "The depth map of the first image is <DEPTH_START><DEPTH_END>."),
        (
            Plan(depth=(56, 3, 127, 0)),
            "The depth map of the first image is "
            "<DEPTH_START><DEPTH_56><DEPTH_3><DEPTH_127><DEPTH_0><DEPTH_END>.",
        ),
        (Plan(actions=()), f"{ACTION_PREFIX} []."),
        (Plan(actions=((), ())), f"{ACTION_PREFIX} [[], []]."),
        (
            Plan(actions=((0.1, -0.2, 0.0, -0.0, 1e-05, 1.5e16, 1.0),)),
            f"{ACTION_PREFIX} [[0.1, -0.2, 0.0, -0.0, 1e-05, 1.5e+16, 1.0]].",
        ),
        (
            Plan(depth=(1,), count=1, subtasks=goals("a"), trajectory=(Point(1, 1),), actions=((1.0,),)),
            "The depth map of the first image is <DEPTH_START><DEPTH_1><DEPTH_END>. "
            "The number of subtasks is 1. The subtask goals are: a at [1, 2]. "
            f"The trajectory of the end effector in the first image is [[1, 1]]. {ACTION_PREFIX} [[1.0]].",
        ),
    ],
)
def test_canonical_text(plan, text):
    assert format_plan(plan) == text


@pytest.mark.parametrize("value", [None, "The number of subtasks is 1.", {"count": 1}])
def test_only_plans_are_formatted(value):
    with pytest.raises(TypeError, match=f"format_plan needs a Plan, actual type: {type(value).__name__}"):
        format_plan(value)


def test_problems_are_not_written():
    assert format_plan(Plan(count=1, problems=("trajectory: malformed",))) == "The number of subtasks is 1."


@given(plans(min_fields=1))
def test_round_trip(plan):
    text = format_plan(plan)
    assert len(text) <= MAX_TEXT_LENGTH
    parsed = parse_plan(text)
    assert parsed == plan
    assert parsed.present == plan.present
    assert parsed.problems == ()


@given(plans(min_fields=1))
def test_round_trip_lenient_has_no_problems(plan):
    parsed = parse_plan(format_plan(plan), strict=False)
    assert parsed == plan
    assert parsed.problems == ()


@given(plans())
def test_deterministic_and_idempotent(plan):
    text = format_plan(plan)
    assert format_plan(plan) == text
    if text:
        assert format_plan(parse_plan(text)) == text


def test_and_alone_is_not_a_description():
    # After ", " it would read as the ", and" separator: "a at [1, 2], and at [3, 4] and c at [5, 6]."
    message = "subtask description must not start with a list separator"
    with pytest.raises(PlanError, match=re.escape(message)):
        Subtask("and", Point(1, 2))
