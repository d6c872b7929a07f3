"""``rewind.until="home"``: a rewind that ends once the planned trajectory starts back home."""

from __future__ import annotations

import json
import math
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import (
    REWIND_INSTRUCTION,
    ConfigError,
    MonitorConfig,
    Plan,
    Point,
    ProgressMonitor,
    ReturnHome,
    RewindScheduler,
    StateError,
)
from progress_monitor.testing import check_rewind_budget, check_state_round_trip

TASK = "pick up the ketchup and place it in the basket"
HOME = Point(100, 100)
NEAR = Point(105, 100)  # 5 px from home
FAR = Point(200, 200)


def plan(count: int, start: Point | None, *rest: Point) -> Plan:
    return Plan(count=count, trajectory=None if start is None else (start, *rest))


def home_config(steps: int = 5, radius: float = 12.0, **rewind: object) -> MonitorConfig:
    return MonitorConfig(
        detectors=[{"type": "count_regression"}],
        rewind={"until": "home", "steps": steps, "home_radius": radius, **rewind},
    )


# --- ReturnHome -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("observed", "answer", "reached"),
    [
        ([plan(2, HOME)], plan(2, HOME), True),
        ([plan(2, HOME)], plan(2, Point(112, 100)), True),  # exactly the radius
        ([plan(2, HOME)], plan(2, Point(113, 100)), False),  # one pixel over
        ([plan(2, HOME)], plan(2, Point(108, 108)), True),  # 11.3 px, diagonal
        ([plan(2, HOME)], plan(2, Point(109, 109)), False),  # 12.7 px
        ([plan(2, HOME)], plan(2, FAR, HOME), False),  # heading home is not being home
        ([plan(2, HOME)], plan(2, None), False),  # no trajectory: cannot tell
        ([plan(2, HOME)], None, False),  # failed query
        ([], plan(2, HOME), False),  # no home known yet
        ([plan(2, None), None, plan(2, FAR), plan(2, HOME)], plan(2, FAR), True),  # first trajectory
    ],
)
def test_home_is_the_first_trajectory_start_and_the_radius_is_inclusive(observed, answer, reached):
    home = ReturnHome(radius=12)
    for p in observed:
        home.observe(p)
    assert home.reached(answer) is reached


@pytest.mark.parametrize(
    ("radius", "message"),
    [
        (0, "radius: must be a number > 0, actual value: 0"),
        (-1.5, "radius: must be a number > 0, actual value: -1.5"),
        (math.nan, "radius: must be a number > 0, actual value: nan"),
        (math.inf, "radius: must be a number > 0, actual value: inf"),
        (True, "radius: must be a number > 0, actual value: True"),
        ("8", "radius: must be a number > 0, actual value: '8'"),
    ],
)
def test_return_home_refuses_a_bad_radius(radius, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        ReturnHome(radius)


def test_return_home_state_round_trip_and_garbage():
    home = ReturnHome()
    home.observe(plan(2, HOME))
    other = ReturnHome()
    other.load_state_dict(json.loads(json.dumps(home.state_dict())))
    assert other.home == (100, 100) and other.reached(plan(1, NEAR))
    other.reset()
    assert other.home is None and other.state_dict() == {"home": None}
    for bad in ({}, {"home": [1]}, {"home": [1, 2, 3]}, {"home": "xy"}):
        with pytest.raises(StateError, match=re.escape("ReturnHome: bad saved state")):
            other.load_state_dict(bad)


# --- RewindScheduler.stop ---------------------------------------------------------------------


@pytest.mark.parametrize(("advances", "cooldown"), [(0, 0), (1, 0), (0, 2), (2, 1)])
def test_stop_ends_the_rewind_at_this_query_and_starts_the_cooldown(advances, cooldown):
    s = RewindScheduler(steps=4, cooldown=cooldown)
    s.reset(TASK)
    s.start()
    for _ in range(advances):
        s.advance()
    assert s.stop() is True
    assert (s.active, s.remaining, s.instruction) == (False, 0, TASK)
    assert s.blocked_by() == ("cooldown" if cooldown else None)
    assert s.stop() is False  # nothing left to stop


# --- the monitor ------------------------------------------------------------------------------

# A count that rises from 1 to 2 and stays: the count detector (the paper's rule) fires at query 2.
BEFORE = [plan(1, HOME), plan(2, FAR), plan(2, FAR)]


@pytest.mark.parametrize(
    ("under_rewind", "length"),
    [
        ([plan(2, HOME)], 1),  # home at the first rewind answer
        ([plan(2, FAR), plan(2, NEAR)], 2),
        ([plan(2, FAR), None, plan(2, None), plan(2, Point(100, 112))], 4),
        ([plan(2, FAR)] * 4 + [plan(2, HOME)], 5),  # home at the last allowed query
        ([plan(2, FAR)] * 6, 5),  # never home: the maximum
    ],
)
def test_a_home_rewind_ends_at_the_first_answer_back_home(under_rewind, length):
    decisions = ProgressMonitor(home_config(steps=5))
    decisions.reset(TASK)
    out = [decisions.step(p) for p in [*BEFORE, *under_rewind]]
    assert out[2].rewind_started and out[2].rewind_remaining == 5
    rewinding = [d.step for d in out if d.rewinding]
    assert rewinding == list(range(2, 2 + length))
    end = out[2 + length]
    assert end.rewind_ended and end.instruction == TASK and end.drop_queued_actions
    assert [d.instruction for d in out[2 : 2 + length]] == [REWIND_INSTRUCTION] * length


def test_home_is_taken_again_in_every_episode():
    monitor = ProgressMonitor(home_config(steps=3))
    monitor.reset(TASK)
    for p in BEFORE:
        monitor.step(p)
    assert monitor.home is not None and monitor.home.home == (100, 100)
    monitor.reset(TASK)
    assert monitor.home.home is None
    monitor.step(plan(2, FAR))
    assert monitor.home.home == (200, 200)


@pytest.mark.parametrize(
    ("rewind", "message"),
    [
        (
            {"until": "home", "mode": "reverse_replay"},
            "rewind.until: needs mode='instruction' (a reverse replay has no rewind queries), "
            "actual value: 'home'",
        ),
        ({"until": "count"}, "rewind.until: Input should be 'steps' or 'home', actual value: 'count'"),
        ({"home_radius": 0}, "rewind.home_radius: Input should be greater than 0, actual value: 0"),
    ],
)
def test_bad_home_settings_are_refused_with_the_field(rewind, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        MonitorConfig(rewind=rewind)


def test_home_settings_round_trip_through_json(tmp_path):
    cfg = home_config(steps=8, radius=6.5)
    path = tmp_path / "home.json"
    path.write_text(cfg.model_dump_json())
    loaded = MonitorConfig.from_file(path)
    assert loaded == cfg and (loaded.rewind.until, loaded.rewind.home_radius) == ("home", 6.5)
    assert MonitorConfig().rewind.until == "steps"  # the paper's fixed length stays the default


# --- properties -------------------------------------------------------------------------------

# Runs of one answer (counts that hold for a while, so the count detector fires often), and
# trajectories at, near and far from home.
answer = st.one_of(
    st.builds(
        Plan,
        count=st.one_of(st.sampled_from([1, 2]), st.none(), st.integers(0, 3)),
        trajectory=st.one_of(st.none(), st.sampled_from([(HOME,), (NEAR, FAR), (FAR,), (FAR, HOME)])),
    ),
    st.none(),
)
answers = st.lists(st.tuples(answer, st.integers(1, 4)), max_size=15).map(
    lambda runs: [a for a, n in runs for _ in range(n)]
)


@settings(max_examples=150)
@given(answers, st.integers(1, 6), st.integers(0, 2), st.one_of(st.none(), st.integers(0, 3)))
def test_a_home_rewind_never_exceeds_its_maximum_and_ends_no_later_than_a_fixed_one(
    plans, steps, cooldown, max_rewinds
):
    cfg = home_config(steps=steps, cooldown=cooldown, max_rewinds=max_rewinds)
    check_rewind_budget(cfg, plans)  # 1 to `steps` queries each, budget and cooldown kept
    fixed = cfg.model_copy(update={"rewind": cfg.rewind.model_copy(update={"until": "steps"})})
    a, b = ProgressMonitor(cfg), ProgressMonitor(fixed)
    a.reset(TASK)
    b.reset(TASK)
    home, steps_only = [a.step(p) for p in plans], [b.step(p) for p in plans]
    first = next((d.step for d in home if d.rewind_started), None)
    # the same answers up to the first rewind: the same decisions, so it starts at the same query
    assert first == next((d.step for d in steps_only if d.rewind_started), None)
    if first is not None:
        assert home[:first] == steps_only[:first]
        end_home = next((d.step for d in home[first + 1 :] if d.rewind_ended), len(plans))
        end_fixed = next((d.step for d in steps_only[first + 1 :] if d.rewind_ended), len(plans))
        assert end_home <= end_fixed <= first + steps


@given(answers, st.integers(0, 40))
def test_a_home_monitor_resumes_with_identical_decisions(plans, cut):
    check_state_round_trip(home_config(steps=4), plans, cut)
