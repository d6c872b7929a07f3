"""The empty-grasp detector and the plan's gripper opening it reads: the rule's boundaries, what
never fires it, the reference rule over random sequences, state round trips, bad settings, and
the opening kept through dict round trips and offline replay."""

from __future__ import annotations

import dataclasses
import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from progress_monitor import (
    MAX_OPENING,
    MIN_OPENING,
    ConfigError,
    EmptyGrasp,
    EmptyGraspConfig,
    MonitorConfig,
    Plan,
    PlanError,
    ProgressMonitor,
    check_detector,
    format_plan,
    parse_plan,
)
from progress_monitor.offline import QueryRecord, read_plan

OPEN, HELD, EMPTY = 0.078, 0.04, 0.002


def fired_at(detector, openings, count=1):
    """Indices at which ``detector`` fires on plans carrying ``openings`` (``None``: no plan)."""
    plans = [None if w is None else Plan(count=count, gripper_opening=w) for w in openings]
    return [i for i, plan in enumerate(plans) if detector.update(i, plan) is not None]


@pytest.mark.parametrize(
    ("kwargs", "openings", "fires"),
    [
        ({"window": 2}, [OPEN, HELD, EMPTY, EMPTY], [3]),
        ({"window": 2}, [EMPTY, HELD, EMPTY, HELD], []),  # a hand that holds something in between
        ({"window": 1}, [OPEN, EMPTY], [1]),
        ({"window": 3}, [EMPTY, EMPTY], []),  # a window not yet full
        ({"window": 2, "closed": 0.01}, [0.01, 0.01, 0.01], []),  # at the limit is not empty
        ({"window": 2, "closed": 0.01}, [0.0099, 0.0099], [1]),
        ({"window": 2}, [-0.001, -0.002], [1]),  # fingers pressed together read below zero
        ({"window": 2}, [EMPTY, EMPTY, EMPTY], [1, 2]),  # fires on every query while it lasts
        ({"window": 2}, [EMPTY, None, EMPTY], [2]),  # skip: a query without a reading is ignored
        ({"window": 2, "on_missing": "reset"}, [EMPTY, None, EMPTY], []),
        ({"window": 2, "enabled": False}, [EMPTY, EMPTY], []),
        ({"window": 2, "closed": 0.05}, [HELD, HELD], [1]),  # a limit above the object's width
    ],
)
def test_empty_grasp_rule_table(kwargs, openings, fires):
    assert fired_at(EmptyGrasp(**kwargs), openings) == fires


def test_plans_without_an_opening_never_fire_it():
    assert fired_at(EmptyGrasp(window=1, closed=MAX_OPENING), [None] * 5) == []
    detector = EmptyGrasp(window=1, closed=MAX_OPENING)
    assert not any(detector.update(i, Plan(count=1)) for i in range(20))


openings = st.floats(MIN_OPENING, MAX_OPENING, allow_nan=False)
readings = st.lists(st.none() | openings, max_size=40)


@given(readings, st.integers(1, 6), st.sampled_from([0.005, 0.01, 0.02]))
def test_fires_exactly_when_the_last_window_readings_are_all_closed(values, window, closed):
    """The reference rule: under ``skip``, the last ``window`` readings (gaps dropped) all below."""
    fires = fired_at(EmptyGrasp(window, closed=closed), values)
    expected, seen = [], []
    for i, value in enumerate(values):
        if value is None:
            continue
        seen.append(value)
        if len(seen) >= window and max(seen[-window:]) < closed:
            expected.append(i)
    assert fires == expected


@given(st.lists(st.none() | st.floats(0.01, MAX_OPENING), max_size=40), st.integers(1, 6))
def test_a_hand_never_closed_on_nothing_never_fires_it(values, window):
    assert fired_at(EmptyGrasp(window, closed=0.01), values) == []


@given(readings, st.integers(1, 5), st.integers(0, 40))
def test_identical_decisions_after_a_state_round_trip(values, window, cut):
    plans = [None if w is None else Plan(count=1, gripper_opening=w) for w in values]
    cut = min(cut, len(plans))
    whole = EmptyGrasp(window)
    expected = [whole.update(i, p) is not None for i, p in enumerate(plans)]
    first = EmptyGrasp(window)
    got = [first.update(i, p) is not None for i, p in enumerate(plans[:cut])]
    second = EmptyGrasp(window)
    second.load_state_dict(first.state_dict())
    got += [second.update(i, p) is not None for i, p in enumerate(plans[cut:], cut)]
    assert got == expected


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"closed": 0.0}, "closed: must be in (0, 1.0] metres, actual value: 0.0"),
        ({"closed": 1.5}, "closed: must be in (0, 1.0] metres, actual value: 1.5"),
        ({"closed": float("nan")}, "closed: must be a number of metres in (0, 1.0], actual value: nan"),
        ({"closed": True}, "closed: must be a number of metres in (0, 1.0], actual value: True"),
        ({"window": 0}, "window: must be an integer >= 1, actual value: 0"),
    ],
)
def test_bad_parameters_name_the_parameter(kwargs, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        EmptyGrasp(**kwargs)


def test_the_config_builds_it_and_rejects_bad_values():
    detector = EmptyGraspConfig(window=4, closed=0.015, name="grasp").build()
    assert (detector.window, detector.closed, detector.name) == (4, 0.015, "grasp")
    with pytest.raises(ConfigError, match=re.escape("detectors.0.closed")):
        MonitorConfig.model_validate({"detectors": [{"type": "empty_grasp", "closed": -1}]})


@pytest.mark.parametrize(
    "detector", [EmptyGrasp(), EmptyGrasp(1, closed=0.05, on_missing="reset"), EmptyGrasp(enabled=False)]
)
def test_the_checker_accepts_it(detector):
    check_detector(detector)


def test_the_monitor_rewinds_on_an_empty_hand():
    config = MonitorConfig.model_validate({"detectors": [{"type": "empty_grasp", "window": 2}]})
    monitor = ProgressMonitor(config)
    monitor.reset("pick up the soup")
    decisions = [monitor.step(Plan(count=1, gripper_opening=w)) for w in (OPEN, HELD, EMPTY, EMPTY)]
    assert [d.rewind_started for d in decisions] == [False, False, False, True]
    assert "gripper closed on nothing" in decisions[-1].anomaly.reason


# Plan.gripper_opening -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (1.5, "gripper_opening must be in [-0.01, 1.0] metres, actual value: 1.5"),
        (-0.02, "gripper_opening must be in [-0.01, 1.0] metres, actual value: -0.02"),
        (float("nan"), "gripper_opening must be a finite number of metres or None, actual value: nan"),
        (float("inf"), "gripper_opening must be a finite number of metres or None, actual value: inf"),
        (True, "gripper_opening must be a finite number of metres or None, actual value: True"),
        ("0.04", "gripper_opening must be a finite number of metres or None, actual value: '0.04'"),
    ],
)
def test_plan_gripper_opening_is_validated(value, message):
    with pytest.raises(PlanError, match=re.escape(message)):
        Plan(count=1, gripper_opening=value)


def test_plan_gripper_opening_is_data_but_not_part_of_the_answer():
    plan = dataclasses.replace(Plan(count=2), gripper_opening=0.04)
    assert plan.gripper_opening == 0.04 and plan == Plan(count=2)  # not compared, like problems
    assert Plan.from_dict(plan.to_dict()).gripper_opening == 0.04
    assert "gripper_opening" not in Plan(count=2).to_dict()  # old plans keep their form
    assert format_plan(plan) == format_plan(Plan(count=2))
    assert parse_plan(format_plan(plan)).gripper_opening is None
    assert Plan(count=1, gripper_opening=0).gripper_opening == 0.0


def test_replay_keeps_what_the_text_cannot_hold():
    recorded = Plan(count=1, count_confidence=0.6, gripper_opening=EMPTY)

    def record(plan):
        return QueryRecord(0, 0, None, format_plan(recorded), plan, None, rewinding=False)

    plan = read_plan(record(recorded), strict=False)
    assert plan == recorded and plan.gripper_opening == EMPTY and plan.count_confidence == 0.6
    bare = read_plan(record(Plan(count=1)), strict=False)
    assert bare.gripper_opening is None and bare.count_confidence is None
