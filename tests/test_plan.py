"""The Plan data model: validation with exact messages, immutability, dict round trip."""

from __future__ import annotations

import dataclasses
import json
import re

import pytest

from progress_monitor import Plan, PlanError, Point, Subtask
from progress_monitor._plan import MAX_COUNT, MAX_TRAJECTORY_POINTS, description_problem

BOWL = Subtask("pick up the black bowl", Point(82, 146))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"count": -1}, "count must be in [0, 64], actual value: -1"),
        ({"count": MAX_COUNT + 1}, "count must be in [0, 64], actual value: 65"),
        ({"count": 1.0}, "count must be an integer or None, actual value: 1.0"),
        ({"count": True}, "count must be an integer or None, actual value: True"),
        ({"trajectory": ((256, 0),)}, "trajectory[0].x must be in [0, 255], actual value: 256"),
        ({"trajectory": ((0, -1),)}, "trajectory[0].y must be in [0, 255], actual value: -1"),
        ({"trajectory": ((0.5, 1),)}, "trajectory[0].x must be an integer, actual value: 0.5"),
        ({"trajectory": ((1, 2, 3),)}, "trajectory[0] must be an (x, y) pair, actual value: (1, 2, 3)"),
        (
            {"trajectory": ((1, 1),) * (MAX_TRAJECTORY_POINTS + 1)},
            "trajectory must have at most 32 points, actual length: 33",
        ),
        ({"depth": (0, 128)}, "depth[1] must be an integer in [0, 127], actual value: 128"),
        ({"depth": (0, True)}, "depth[1] must be an integer in [0, 127], actual value: True"),
        ({"depth": (-1,)}, "depth[0] must be an integer in [0, 127], actual value: -1"),
        ({"depth": [3, "4"]}, "depth[1] must be an integer in [0, 127], actual value: '4'"),
        ({"trajectory": (Point(True, 1),)}, "trajectory[0].x must be an integer, actual value: True"),
        (
            {"trajectory": (Point(1, 1), Point(256, 1))},
            "trajectory[1].x must be in [0, 255], actual value: 256",
        ),
        ({"trajectory": (Point(1.0, 1),)}, "trajectory[0].x must be an integer, actual value: 1.0"),
        ({"actions": ((1.0, float("inf")),)}, "actions[0][1] must be finite, actual value: inf"),
        ({"actions": ((float("inf"), float("-inf")),)}, "actions[0][0] must be finite, actual value: inf"),
        (
            {"actions": ((1.0,), (1.0, 2.0))},
            "action rows must all have the same length, actual lengths: [1, 2]",
        ),
        ({"actions": ((0.0, float("nan")),)}, "actions[0][1] must be finite, actual value: nan"),
        (
            {"actions": ((0.0,), (0.0, 1.0))},
            "action rows must all have the same length, actual lengths: [1, 2]",
        ),
        ({"actions": (("a",),)}, "actions must be rows of numbers"),
        ({"subtasks": ("pick",)}, "subtasks[0] must be a Subtask, actual value: 'pick'"),
        (
            {"subtasks": (BOWL, Subtask(None, Point(1, 1)))},
            "subtasks must all have descriptions or all have none",
        ),
    ],
)
def test_invalid_plans_name_the_field_and_value(kwargs, message):
    with pytest.raises(PlanError, match=re.escape(message)):
        Plan(**kwargs)


class _Point(Point):
    pass


class _Float(float):
    pass


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [  # what the checks keep or convert, on both sides of their fast paths
        ({"depth": [0, 127]}, {"depth": (0, 127)}),
        ({"depth": ()}, {"depth": ()}),
        ({"trajectory": [Point(0, 255)]}, {"trajectory": (Point(0, 255),)}),
        ({"trajectory": [(3, 4), _Point(5, 6)]}, {"trajectory": (Point(3, 4), Point(5, 6))}),
        ({"actions": ((1.0, -0.0),)}, {"actions": ((1.0, -0.0),)}),
        ({"actions": [[1, 2]]}, {"actions": ((1.0, 2.0),)}),
        ({"actions": ((_Float(1.5),),)}, {"actions": ((1.5,),)}),
        ({"actions": ((1e308, 1e308),)}, {"actions": ((1e308, 1e308),)}),  # the sum overflows; values finite
        ({"actions": ((), ())}, {"actions": ((), ())}),
        ({"subtasks": [BOWL]}, {"subtasks": (BOWL,)}),
    ],
)
def test_valid_plans_keep_their_values_in_canonical_types(kwargs, expected):
    plan = Plan(**kwargs)
    for name, value in expected.items():
        got = getattr(plan, name)
        assert got == value and repr(got) == repr(value)
        assert all(type(p) is Point for p in plan.trajectory or ())
        assert all(type(v) is float for row in plan.actions or () for v in row)


@pytest.mark.parametrize(
    ("description", "problem"),
    [
        ("pick up the bowl, then the cup.", None),
        ("put item [A] in the box", None),
        ("place it on the plate at the left", None),
        ("", "must not be empty"),
        ("two  spaces", "must use single spaces, with no leading, trailing or repeated whitespace"),
        ("line\nbreak", "must use single spaces, with no leading, trailing or repeated whitespace"),
        (" leading", "must use single spaces, with no leading, trailing or repeated whitespace"),
        (", then", "must not start with a list separator (',', '.', ';', ':' or 'and')"),
        ("and then lift", "must not start with a list separator (',', '.', ';', ':' or 'and')"),
        ("go to [12, 34] first", "must not contain a bracketed integer pair, which reads as a point"),
        ("x" * 301, "must be at most 300 characters, actual length: 301"),
    ],
)
def test_description_rules(description, problem):
    assert description_problem(description) == problem


def test_words_that_start_with_and_are_fine():
    assert description_problem("android arm grasps the cup") is None


def test_subtask_rejects_bad_descriptions():
    with pytest.raises(PlanError, match=re.escape("subtask description must not be empty: ''")):
        Subtask("", Point(1, 1))
    with pytest.raises(PlanError, match=re.escape("subtask point.x must be in [0, 255], actual value: 300")):
        Subtask("grasp", (300, 1))


def test_plans_are_immutable_and_normalised():
    plan = Plan(count=1, subtasks=[BOWL], trajectory=[(1, 2)], depth=[3, 4], actions=[[0, 1]])
    assert plan.subtasks == (BOWL,)
    assert plan.trajectory == (Point(1, 2),)
    assert plan.depth == (3, 4)
    assert plan.actions == ((0.0, 1.0),)
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.count = 2  # type: ignore[misc]


def test_present_and_next_point():
    assert Plan().present == frozenset()
    plan = Plan(count=0, subtasks=())
    assert plan.present == {"count", "subtasks"}
    assert plan.next_point is None
    assert Plan(subtasks=(BOWL,)).next_point == Point(82, 146)


def test_problems_do_not_affect_equality():
    assert Plan(count=1, problems=("trajectory: malformed",)) == Plan(count=1)


@pytest.mark.parametrize(
    "plan",
    [
        Plan(),
        Plan(count=2, subtasks=(BOWL, Subtask("place it on the plate", Point(178, 89)))),
        Plan(subtasks=(Subtask(None, Point(0, 255)),), trajectory=(Point(1, 2),), depth=(0, 127)),
        Plan(actions=((0.25, -1.0, 1e-9),)),
    ],
)
def test_dict_round_trip_through_json(plan):
    assert Plan.from_dict(json.loads(json.dumps(plan.to_dict()))) == plan


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"count": 1, "extra": 2}, "unknown plan fields: ['extra']"),
        ({"subtasks": [{"description": "x"}]}, "malformed plan dict"),
        ([1, 2], "a plan dict must be a mapping"),
    ],
)
def test_from_dict_errors(data, message):
    with pytest.raises(PlanError, match=re.escape(message)):
        Plan.from_dict(data)
