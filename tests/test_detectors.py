"""Detectors: the count and stagnation rules at every window boundary, combinators, properties."""

from __future__ import annotations

import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from progress_monitor import (
    AllOf,
    AnyOf,
    ConfigError,
    CountRegression,
    DetectorCheckError,
    Plan,
    Point,
    TrajectoryStagnation,
    check_detector,
)
from progress_monitor.detectors import trajectory_spread


def feed_counts(detector, counts):
    """Fired-or-not for each query, feeding counts (None = a query without a count)."""
    return [
        detector.update(i, None if c is None else Plan(count=c)) is not None for i, c in enumerate(counts)
    ]


def traj(*xy):
    return tuple(Point(x, y) for x, y in xy)


# --- CountRegression -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("counts", "fired"),
    [
        # one short of a check: two readings never fire
        ([1, 2], [False, False]),
        # exactly enough (3 readings): c[-2], c[-1] both >= c[-3] + 1
        ([1, 2, 2], [False, False, True]),
        ([1, 2, 3], [False, False, True]),
        # an isolated spike is ignored
        ([1, 2, 1], [False, False, False]),
        ([1, 1, 2], [False, False, False]),
        # window full (4 readings): must also hold against c[-4]
        ([2, 1, 2, 2], [False, False, False, False]),
        ([1, 1, 2, 2], [False, False, False, True]),
        # one over the window: the oldest reading has dropped out
        ([3, 1, 1, 2, 2], [False, False, False, False, True]),
        # steady or falling counts never fire (no decrease trigger by default)
        ([3, 3, 3, 3, 3, 3], [False] * 6),
        ([5, 4, 2, 1, 0, 0], [False] * 6),
    ],
)
def test_count_regression_rule_table(counts, fired):
    assert feed_counts(CountRegression(), counts) == fired


@pytest.mark.parametrize(
    ("counts", "fired"),
    [
        ([4, 2, 2], [False, False, True]),
        ([4, 3, 2], [False, False, False]),  # c[-2] is only 1 below c[-3]
        ([4, 4, 2, 2], [False, False, False, True]),
        ([4, 4, 3, 2], [False, False, False, False]),
    ],
)
def test_count_regression_decrease_trigger(counts, fired):
    assert feed_counts(CountRegression(drop=2), counts) == fired


def test_decrease_must_hold_against_the_fourth_reading():
    assert feed_counts(CountRegression(drop=2), [2, 4, 2, 2]) == [False, False, False, False]
    assert feed_counts(CountRegression(drop=2), [4, 4, 2, 2]) == [False, False, False, True]


def test_count_regression_reason_names_readings():
    det = CountRegression()
    feed_counts(det, [1, 2])
    anomaly = det.update(2, Plan(count=2))
    assert anomaly is not None
    assert anomaly.detector == "count_regression"
    assert anomaly.step == 2
    assert anomaly.reason == "remaining-subtask count rose: recent [2, 2] are all >= 1 above earlier [1]"


@pytest.mark.parametrize(
    ("policy", "counts", "fired"),
    [
        ("skip", [1, None, 2, None, 2], [False, False, False, False, True]),
        ("reset", [1, None, 2, None, 2], [False] * 5),
        ("reset", [1, None, 1, 2, 2], [False, False, False, False, True]),
    ],
)
def test_count_missing_policy(policy, counts, fired):
    assert feed_counts(CountRegression(on_missing=policy), counts) == fired


def test_plan_without_count_is_missing():
    det = CountRegression(on_missing="reset")
    det.update(0, Plan(count=1))
    det.update(1, Plan(trajectory=traj((1, 1))))
    assert len(det.history) == 0


def test_disabled_detector_records_nothing():
    det = CountRegression(enabled=False)
    assert feed_counts(det, [1, 2, 2, 3, 3]) == [False] * 5
    assert len(det.history) == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"window": 2}, "window: must be >= confirm + 1 = 3, actual value: 2"),
        ({"confirm": 0}, "confirm: must be an integer >= 1, actual value: 0"),
        ({"rise": 0}, "rise: must be an integer >= 1, actual value: 0"),
        ({"drop": 0}, "drop: must be an integer >= 1, actual value: 0"),
        ({"window": 4.0}, "window: must be an integer >= 2, actual value: 4.0"),
        ({"on_missing": "hold"}, "on_missing: must be one of skip, reset, actual value: 'hold'"),
    ],
)
def test_count_regression_bad_parameters(kwargs, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        CountRegression(**kwargs)


@given(st.lists(st.integers(0, 64), max_size=40))
def test_non_increasing_counts_never_fire(counts):
    counts = sorted(counts, reverse=True)
    assert not any(feed_counts(CountRegression(), counts))


@given(st.lists(st.one_of(st.none(), st.integers(0, 64)), max_size=40), st.integers(2, 6), st.integers(1, 3))
def test_count_regression_fires_only_on_a_confirmed_rise(counts, window, rise):
    confirm = window - 1 if window <= 3 else 2
    det = CountRegression(window, confirm=confirm, rise=rise)
    seen = []
    for i, c in enumerate(counts):
        fired = det.update(i, None if c is None else Plan(count=c)) is not None
        if c is not None:
            seen.append(c)
        if fired:
            kept = seen[-window:]
            assert min(kept[-confirm:]) >= max(kept[:-confirm]) + rise


# --- TrajectoryStagnation --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("n", "fires_at_last"),
    [(7, False), (8, True), (9, True)],  # one short, exactly full, one over
)
def test_stagnation_window_boundary(n, fires_at_last):
    det = TrajectoryStagnation()
    plan = Plan(trajectory=traj((10, 10), (50, 60)))
    results = [det.update(i, plan) is not None for i in range(n)]
    assert results[-1] is fires_at_last
    assert not any(results[:7])


def test_stagnation_resets_on_change():
    det = TrajectoryStagnation(window=3)
    a, b = Plan(trajectory=traj((1, 1))), Plan(trajectory=traj((2, 1)))
    assert [det.update(i, p) is not None for i, p in enumerate([a, a, b, a, a, a])] == [
        False,
        False,
        False,
        False,
        False,
        True,
    ]


@pytest.mark.parametrize(
    ("tolerance", "jitter", "fires"),
    [(0, 0, True), (0, 1, False), (1, 1, True), (2, 1, True), (1.5, 2, False)],
)
def test_stagnation_tolerance(tolerance, jitter, fires):
    det = TrajectoryStagnation(window=4, tolerance=tolerance)
    plans = [
        Plan(trajectory=traj((100 + jitter * (i % 2), 80), (120, 90 - jitter * (i % 2)))) for i in range(4)
    ]
    results = [det.update(i, p) is not None for i, p in enumerate(plans)]
    assert results[-1] is fires


def test_stagnation_different_lengths_never_agree():
    det = TrajectoryStagnation(window=2, tolerance=255)
    det.update(0, Plan(trajectory=traj((1, 1))))
    assert det.update(1, Plan(trajectory=traj((1, 1), (2, 2)))) is None


def test_stagnation_reason():
    det = TrajectoryStagnation(window=2, tolerance=1)
    det.update(4, Plan(trajectory=traj((1, 1))))
    anomaly = det.update(5, Plan(trajectory=traj((2, 1))))
    assert anomaly is not None
    assert anomaly.reason == "planned trajectory unchanged for 2 queries (steps 4..5, spread 1 px <= 1 px)"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"window": 1}, "window: must be an integer >= 2, actual value: 1"),
        ({"tolerance": -1}, "tolerance: must be a finite number >= 0, actual value: -1"),
        ({"tolerance": float("nan")}, "tolerance: must be a finite number >= 0, actual value: nan"),
        ({"tolerance": "1"}, "tolerance: must be a number >= 0, actual value: '1'"),
    ],
)
def test_stagnation_bad_parameters(kwargs, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        TrajectoryStagnation(**kwargs)


points = st.builds(Point, st.integers(0, 255), st.integers(0, 255))
trajectories = st.lists(points, min_size=0, max_size=5).map(tuple)


@given(trajectories, st.integers(2, 12), st.floats(0, 10))
def test_window_identical_trajectories_fire_and_one_fewer_never(trajectory, window, tolerance):
    det = TrajectoryStagnation(window, tolerance=tolerance)
    plan = Plan(trajectory=trajectory)
    results = [det.update(i, plan) is not None for i in range(window)]
    assert results == [False] * (window - 1) + [True]


@given(st.lists(trajectories, min_size=2, max_size=12), st.integers(0, 5))
def test_stagnation_fires_exactly_when_spread_within_tolerance(history, tolerance):
    window = len(history)
    det = TrajectoryStagnation(window, tolerance=tolerance)
    results = [det.update(i, Plan(trajectory=t)) for i, t in enumerate(history)]
    assert all(r is None for r in results[:-1])
    assert (results[-1] is not None) == (trajectory_spread(tuple(history)) <= tolerance)


def test_trajectory_spread_cases():
    assert trajectory_spread(()) == 0.0
    assert trajectory_spread((traj((1, 2)), traj((4, 0)))) == 3.0
    assert trajectory_spread((traj((1, 2)), traj())) == float("inf")


# --- combinators and the conformance checker -------------------------------------------------


def test_any_of_reports_first_and_updates_all():
    count, stag = CountRegression(), TrajectoryStagnation(window=3)
    det = AnyOf(count, stag)
    plans = [Plan(count=c, trajectory=traj((5, 5))) for c in (1, 2, 2)]
    results = [det.update(i, p) for i, p in enumerate(plans)]
    assert results[2] is not None
    assert results[2].detector == "count_regression"
    assert len(stag.history) == 3  # the second child saw every query too


def test_all_of_needs_every_enabled_child():
    det = AllOf(CountRegression(), TrajectoryStagnation(window=3))
    plans = [Plan(count=c, trajectory=traj((5, 5))) for c in (1, 2, 2)]
    results = [det.update(i, p) for i, p in enumerate(plans)]
    assert results[2] is not None
    assert results[2].detector == "AllOf(count_regression,trajectory_stagnation)"
    det.reset()
    results = [det.update(i, Plan(count=1, trajectory=traj((5, 5)))) for i in range(3)]
    assert results == [None, None, None]


def test_all_of_ignores_disabled_children_and_never_fires_when_all_disabled():
    det = AllOf(CountRegression(), TrajectoryStagnation(window=2, enabled=False))
    assert [det.update(i, Plan(count=c)) is not None for i, c in enumerate((1, 2, 2))] == [False, False, True]
    none = AllOf(CountRegression(enabled=False))
    assert [none.update(i, Plan(count=c)) for i, c in enumerate((1, 2, 2))] == [None] * 3


def test_combinator_rejects_duplicates_and_non_detectors():
    with pytest.raises(ConfigError, match=re.escape("detectors: names must be unique")):
        AnyOf(CountRegression(), CountRegression())
    with pytest.raises(ConfigError, match=re.escape("detectors[0]: must follow the Detector protocol")):
        AnyOf(object())


def test_combinator_state_round_trip():
    det = AnyOf(CountRegression(), TrajectoryStagnation(window=3))
    det.update(0, Plan(count=1, trajectory=traj((1, 1))))
    det.update(1, Plan(count=2, trajectory=traj((1, 1))))
    clone = AnyOf(CountRegression(), TrajectoryStagnation(window=3))
    clone.load_state_dict(det.state_dict())
    plan = Plan(count=2, trajectory=traj((1, 1)))
    assert clone.update(2, plan) == det.update(2, plan)


@pytest.mark.parametrize(
    "detector",
    [
        CountRegression(),
        CountRegression(drop=2, on_missing="reset"),
        TrajectoryStagnation(),
        TrajectoryStagnation(window=3, tolerance=2, on_missing="reset"),
        AnyOf(CountRegression(), TrajectoryStagnation()),
        AllOf(CountRegression(), TrajectoryStagnation(window=2)),
    ],
    ids=repr,
)
def test_our_detectors_pass_the_conformance_checker(detector):
    check_detector(detector)


class LeakyDetector:
    """Forgets to clear its state on reset: the checker must catch it."""

    name = "leaky"

    def __init__(self):
        self.seen = 0

    def update(self, step, plan):
        self.seen += 1
        from progress_monitor import Anomaly

        return Anomaly(self.name, step, "five queries seen") if self.seen == 5 else None

    def reset(self):
        pass


class WrongStepDetector(LeakyDetector):
    name = "wrong-step"

    def update(self, step, plan):
        from progress_monitor import Anomaly

        return Anomaly(self.name, step + 1, "off by one")

    def reset(self):
        self.seen = 0


def test_checker_catches_state_surviving_reset():
    with pytest.raises(DetectorCheckError, match="results after reset\\(\\) differ from a fresh detector"):
        check_detector(LeakyDetector())


def test_checker_catches_wrong_step_and_non_detectors():
    with pytest.raises(DetectorCheckError, match="the anomaly's step must be the query's step 0"):
        check_detector(WrongStepDetector())
    with pytest.raises(DetectorCheckError, match="does not follow the Detector protocol"):
        check_detector(object())
