"""The detectors beyond the paper's two: progress stall, debounced count regression, count confidence;
their boundary tables, what never fires them, and the conformance checker on each."""

from __future__ import annotations

import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import (
    ConfigError,
    CountConfidence,
    CountRegression,
    DebouncedCountRegression,
    Plan,
    ProgressStall,
    check_detector,
)
from progress_monitor.detectors import (
    CountConfidenceConfig,
    DebouncedCountRegressionConfig,
    ProgressStallConfig,
)


def fired_at(detector, counts=None, confidences=None):
    """Indices at which ``detector`` fires on plans built from counts (or from confidences)."""
    if confidences is not None:
        plans = [None if p is None else Plan(count=1, count_confidence=p) for p in confidences]
    else:
        plans = [None if c is None else Plan(count=c) for c in counts]
    return [i for i, plan in enumerate(plans) if detector.update(i, plan) is not None]


# ProgressStall --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "counts", "fires"),
    [
        ({"default": 3}, [1, 1, 1], []),  # exactly T queries at the low: no
        ({"default": 3}, [1, 1, 1, 1], [3]),  # one more: fires
        ({"default": 3}, [1, 1, 1, 1, 1], [3, 4]),  # and keeps firing while stalled
        ({"default": 3}, [2, 2, 2, 1, 1, 1], []),  # a new low restarts the clock
        ({"default": 3}, [1, 2, 2, 1], [3]),  # a rise (a drop) does not
        ({"default": 3}, [2, 1, 2, 1, 2], [4]),  # nor does a 1 <-> 2 flicker
        ({"default": 3}, [1, 0, 0, 0, 0], [4]),  # count 0 (the model says done) stalls too
        ({"thresholds": {2: 5, 1: 2}, "default": None}, [2, 2, 2, 2, 2, 1, 1, 1], [7]),
        ({"thresholds": {2: 5, 1: 2}, "default": None}, [3] * 30, []),  # no limit at count 3
        ({"thresholds": {1: 2}, "default": 4}, [3, 3, 3, 3, 3], [4]),
        ({"default": None}, [1] * 50, []),
        ({"default": 3}, [1, None, 1, None, 1, 1], [5]),  # skip: gaps do not count
        ({"default": 3, "on_missing": "reset"}, [1, 1, 1, None, 1, 1], []),
        ({"default": 1, "enabled": False}, [1, 1, 1], []),
        # confirm: a lower count is progress after that many readings in a row below the best
        ({"thresholds": {2: 4, 1: 3}, "default": None, "confirm": 2}, [2, 2, 1, 2, 2], [4]),  # lone 1
        ({"thresholds": {2: 4, 1: 3}, "default": None}, [2, 2, 1, 2, 2], []),  # (without: moved to 1)
        ({"thresholds": {2: 4, 1: 3}, "default": None, "confirm": 2}, [2, 2, 1, 1, 1, 1], [5]),  # 1 from i=2
        ({"thresholds": {2: 3, 1: 9}, "default": None, "confirm": 3}, [2, 2, 1, 1, 1], [3]),  # old limit runs
        # the run counts at its highest count, 2 (not 1, whose limit is 10)
        ({"thresholds": {2: 4, 1: 10}, "default": None, "confirm": 2}, [3, 2, 1, 2, 2, 2, 2], [5, 6]),
        ({"default": 2, "confirm": 2}, [5, 4, 3, 2, 1, 0], []),  # the 3 confirming 4 starts the next run
        ({"default": 4, "confirm": 2}, [3, 2, None, 2, 3, 3, 3], [6]),  # a gap does not break a run
        ({"default": 4, "confirm": 2, "on_missing": "reset"}, [3, 2, None, 2, 2, 2, 2, 2], [7]),
        ({"default": 2, "confirm": 2}, [0, 0, 0], [2]),  # nothing below 0: its limit alone
    ],
)
def test_progress_stall_rule_table(kwargs, counts, fires):
    assert fired_at(ProgressStall(**kwargs), counts) == fires


def test_progress_stall_reason_names_the_count_and_the_limit():
    det = ProgressStall({1: 2}, default=None)
    anomalies = [det.update(i, Plan(count=c)) for i, c in enumerate([2, 1, 1, 1])]
    assert anomalies[3].reason == (
        "no progress: the remaining-subtask count has not gone below 1 for 3 queries (since step 1; limit 2)"
    )


@given(st.lists(st.integers(1, 6), min_size=1, max_size=20), st.integers(1, 8), st.integers(0, 10))
def test_progress_stall_never_fires_while_a_new_low_comes_every_t_queries(plateaus, limit, start):
    """Progress at least every T queries (a new lowest count), whatever the values in between."""
    counts, level = [], 64
    for length in plateaus:
        level -= 1
        counts += [level] * min(length, limit)
    assert fired_at(ProgressStall(default=limit), counts) == []


@given(
    st.lists(st.integers(1, 6), min_size=1, max_size=20),
    st.integers(1, 8),
    st.integers(1, 4),
    st.lists(st.booleans(), max_size=200),
)
def test_a_debounced_stall_never_fires_within_its_progress_bound(plateaus, spare, confirm, gaps):
    """New lows at least every ``min(T) - confirm + 1`` readings (gaps between them skipped):
    never fires, as ``progress_bounds`` promises."""
    config = ProgressStallConfig(default=confirm - 1 + spare, confirm=confirm)
    plateau = config.progress_bounds()["max_plateau"]
    assert plateau == spare
    counts, level = [], 64
    for length in plateaus:
        level -= 1
        counts += [level] * min(length, plateau)
    gapped = [c for i, c in enumerate(counts) for c in ([None, c] if i < len(gaps) and gaps[i] else [c])]
    assert fired_at(config.build(), gapped) == []


@given(st.lists(st.integers(0, 4), max_size=40), st.integers(1, 4), st.integers(4, 8))
def test_the_debounced_stall_follows_its_rule_on_any_counts(counts, confirm, limit):
    """Against the rule written out plainly: a run of ``confirm`` readings below the best makes the
    run's highest count the best, its clock started at the run's first reading, and what follows
    the run's last reading at that count begins the next run; anything else ticks the clock of the
    best count."""
    expected, best, since, run = [], None, 0, []
    for c in counts:
        if best is None:
            best, since = c, 1
        elif c < best:
            run.append(c)
            if len(run) == confirm:
                best, since = max(run), confirm
                run = run[len(run) - run[::-1].index(best) :]  # what follows its last highest reading
            else:
                since += 1
        else:
            run, since = [], since + 1
        expected.append(since > limit)
    det = ProgressStall(default=limit, confirm=confirm)
    assert [det.update(i, Plan(count=c)) is not None for i, c in enumerate(counts)] == expected


@given(st.integers(0, 64), st.integers(1, 12), st.integers(0, 20))
def test_progress_stall_fires_at_the_reading_after_t(count, limit, extra):
    counts = [count] * (limit + 1 + extra)
    assert fired_at(ProgressStall(default=limit), counts)[0] == limit


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"default": 0}, "default: must be an integer >= 1, actual value: 0"),
        ({"thresholds": {1: 0}}, "thresholds[1]: must be an integer >= 1, actual value: 0"),
        ({"thresholds": {-1: 3}}, "thresholds: must be an integer >= 0, actual value: -1"),
        ({"on_missing": "hold"}, "on_missing: must be one of skip, reset, actual value: 'hold'"),
        ({"confirm": 0}, "confirm: must be an integer >= 1, actual value: 0"),
    ],
)
def test_progress_stall_bad_parameters(kwargs, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        ProgressStall(**kwargs)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"thresholds": {"1": 0}},
            "thresholds: Value error, the limit of count 1 must be >= 1, actual value: 0",
        ),
        ({"thresholds": {"99": 3}}, "thresholds: Value error, count 99 must be in [0, 64]"),
        ({"default": 0}, "default: Input should be greater than or equal to 1, actual value: 0"),
        ({"confirm": 0}, "confirm: Input should be greater than or equal to 1, actual value: 0"),
        (
            {"thresholds": {"2": 12, "1": 2}, "default": None, "confirm": 3},
            "progress_stall.confirm: a lower count needs 3 readings, more than the limits {1: 2} allow",
        ),
        (
            {"default": 2, "confirm": 3},
            "progress_stall.confirm: a lower count needs 3 readings, more than the limits "
            "{'default': 2} allow",
        ),
    ],
)
def test_progress_stall_config_errors(data, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        ProgressStallConfig.model_validate(data)


# DebouncedCountRegression ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "counts", "fires"),
    [
        ({"window": 4, "smooth": 3}, [1, 1, 2, 1, 2, 1, 1, 2, 1], []),  # 1 <-> 2 flicker
        ({"window": 4, "smooth": 3}, [2, 2, 1, 1, 2, 2, 1, 1, 2, 2, 1, 1], [6, 10]),  # pairs get through
        ({"window": 4, "smooth": 3, "confirm": 3}, [2, 2, 1, 1, 2, 2, 1, 1, 2, 2, 1, 1], []),
        ({"window": 4, "smooth": 3}, [1, 1, 2, 2, 2], [4]),  # a rise that stays: one query later
        ({"window": 4, "smooth": 5}, [1, 1, 1, 2, 2, 2, 2], [6]),
        ({"window": 4, "smooth": 1}, [1, 1, 2, 2], [3]),  # smooth=1: the plain rule
        ({"window": 4, "smooth": 3}, [1, 1, None, 2, None, 2, 2], [6]),  # gaps skipped
        ({"window": 4, "smooth": 3, "on_missing": "reset"}, [1, 1, 2, 2, None, 2], []),
        ({"window": 4, "smooth": 3, "drop": 2}, [3, 3, 3, 1, 1, 1], [5]),
    ],
)
def test_debounced_rule_table(kwargs, counts, fires):
    assert fired_at(DebouncedCountRegression(**kwargs), counts) == fires


@given(
    st.lists(st.one_of(st.none(), st.integers(0, 5)), max_size=40),
    st.integers(2, 3),
    st.integers(3, 7),
    st.integers(1, 2),
)
def test_debounced_with_smooth_1_is_count_regression(counts, confirm, window, rise):
    window = max(window, confirm + 1)
    plain = CountRegression(window, confirm=confirm, rise=rise)
    debounced = DebouncedCountRegression(window, smooth=1, confirm=confirm, rise=rise)
    plans = [None if c is None else Plan(count=c) for c in counts]
    assert [plain.update(i, p) for i, p in enumerate(plans)] == [
        None if a is None else type(a)(plain.name, a.step, a.reason)
        for a in (debounced.update(i, p) for i, p in enumerate(plans))
    ]


@st.composite
def progress_with_spikes(draw):
    """A non-increasing count with isolated one-query spikes above it."""
    base = sorted(draw(st.lists(st.integers(0, 6), min_size=1, max_size=30)), reverse=True)
    counts = []
    for i, c in enumerate(base):
        spike = i > 0 and draw(st.booleans()) and (not counts or counts[-1] <= c + 64)
        counts.append(c)
        if spike:
            counts += [c + draw(st.integers(1, 3)), c]
    return counts


@settings(max_examples=200)
@given(progress_with_spikes(), st.integers(3, 8))
def test_debounced_never_fires_on_progress_with_isolated_spikes(counts, window):
    assert fired_at(DebouncedCountRegression(window, smooth=3), counts) == []


@given(st.integers(1, 5), st.sampled_from([1, 3, 5, 7]), st.integers(3, 6), st.integers(0, 6))
def test_debounced_fires_within_its_latency_after_a_rise_that_stays(level, smooth, window, extra):
    config = DebouncedCountRegressionConfig(window=window, smooth=smooth)
    settle, within = config.regression_latency()
    counts = [level] * (settle + extra) + [level + 1] * (within + 3)
    fires = fired_at(config.build(), counts)
    assert fires and fires[0] < settle + extra + within


# CountConfidence ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "confidences", "fires"),
    [
        ({"window": 2, "threshold": 0.5}, [0.9, 0.4, 0.8, 0.3, 0.2], [4]),
        ({"window": 2, "threshold": 0.5}, [0.5, 0.5, 0.5], []),  # at the threshold is not low
        ({"window": 2, "threshold": 0.5}, [0.49, 0.49], [1]),
        ({"window": 1, "threshold": 0.5}, [0.9, 0.1], [1]),
        ({"window": 3, "threshold": 0.5}, [0.1, 0.1], []),  # a window not yet full
        ({"window": 2, "threshold": None, "drop": 0.3}, [0.9, 0.7, 0.6], []),
        ({"window": 2, "threshold": None, "drop": 0.3}, [0.9, 0.6, 0.6], [2]),  # <= peak - drop
        ({"window": 2, "threshold": None, "drop": 0.3}, [0.5, 0.3, 0.3], []),  # low, but not fallen
        ({"window": 2, "threshold": 0.5}, [0.1, None, 0.1], [2]),  # skip: gaps ignored
        ({"window": 2, "threshold": 0.5, "on_missing": "reset"}, [0.1, None, 0.1], []),
        ({"window": 2, "threshold": 0.5, "enabled": False}, [0.1, 0.1], []),
    ],
)
def test_count_confidence_rule_table(kwargs, confidences, fires):
    assert fired_at(CountConfidence(**kwargs), confidences=confidences) == fires


def test_plans_without_confidence_never_fire_it():
    assert fired_at(CountConfidence(window=1, threshold=1.0), counts=[1] * 20) == []


@given(st.lists(st.floats(0.5, 1.0), max_size=30), st.integers(1, 5))
def test_confident_and_never_falling_never_fires(confidences, window):
    det = CountConfidence(window, threshold=0.5, drop=0.2)
    assert fired_at(det, confidences=sorted(confidences)) == []


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"threshold": 0.0}, "threshold: must be in (0, 1], actual value: 0.0"),
        ({"threshold": 1.5}, "threshold: must be in (0, 1], actual value: 1.5"),
        ({"threshold": None}, "threshold: set threshold or drop (or both), actual value: None"),
        ({"drop": float("nan")}, "drop: must be a number in (0, 1], actual value: nan"),
        ({"window": 0}, "window: must be an integer >= 1, actual value: 0"),
    ],
)
def test_count_confidence_bad_parameters(kwargs, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        CountConfidence(**kwargs)


def test_count_confidence_config_needs_a_trigger():
    with pytest.raises(ConfigError, match=re.escape("config: Value error, set threshold or drop (or both)")):
        CountConfidenceConfig(threshold=None)


# Plan.count_confidence ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (1.5, "count_confidence must be in [0, 1], actual value: 1.5"),
        (-0.1, "count_confidence must be in [0, 1], actual value: -0.1"),
        (float("nan"), "count_confidence must be in [0, 1], actual value: nan"),
        (True, "count_confidence must be a number in [0, 1] or None, actual value: True"),
        ("0.5", "count_confidence must be a number in [0, 1] or None, actual value: '0.5'"),
    ],
)
def test_plan_count_confidence_is_validated(value, message):
    from progress_monitor import PlanError

    with pytest.raises(PlanError, match=re.escape(message)):
        Plan(count=1, count_confidence=value)


def test_plan_count_confidence_is_data_but_not_part_of_the_answer():
    import dataclasses

    from progress_monitor import format_plan, parse_plan

    plan = dataclasses.replace(Plan(count=2), count_confidence=0.75)
    assert plan.count_confidence == 0.75 and plan == Plan(count=2)  # not compared, like problems
    assert Plan.from_dict(plan.to_dict()).count_confidence == 0.75
    assert "count_confidence" not in Plan(count=2).to_dict()  # old plans keep their form
    assert format_plan(plan) == format_plan(Plan(count=2))
    assert parse_plan(format_plan(plan)).count_confidence is None
    assert Plan(count=1, count_confidence=1).count_confidence == 1.0


# The checker on every detector ----------------------------------------------------------------


@pytest.mark.parametrize(
    "detector",
    [
        ProgressStall(),
        ProgressStall({1: 3, 2: 5}, default=None, on_missing="reset"),
        ProgressStall(default=2),
        ProgressStall({2: 6, 1: 4}, default=None, confirm=3),
        DebouncedCountRegression(),
        DebouncedCountRegression(4, smooth=1, drop=2, on_missing="reset"),
        CountConfidence(),
        CountConfidence(1, threshold=None, drop=0.3, on_missing="reset"),
    ],
    ids=repr,
)
def test_new_detectors_pass_the_conformance_checker(detector):
    check_detector(detector)


# The checker's optional members -----------------------------------------------------------------


class _Base:
    """A correct detector with every optional member: fires on the third reading of a count."""

    name = "base"

    def __init__(self):
        self.enabled = True
        self.seen = 0

    def update(self, step, plan):
        from progress_monitor import Anomaly

        if not self.enabled or plan is None or plan.count is None:
            return None
        self.seen += 1
        return Anomaly(self.name, step, "third") if self.seen == 3 else None

    def reset(self):
        self.seen = 0

    def state_dict(self):
        return {"seen": self.seen}

    def load_state_dict(self, state):
        self.seen = state["seen"]


class FiresWhenDisabled(_Base):
    def update(self, step, plan):
        from progress_monitor import Anomaly

        return Anomaly(self.name, step, "always") if not self.enabled else super().update(step, plan)


class RecordsWhenDisabled(_Base):
    def update(self, step, plan):
        enabled, self.enabled = self.enabled, True
        try:
            result = super().update(step, plan)
        finally:
            self.enabled = enabled
        return result if enabled else None


class SavesHalf(_Base):
    def load_state_dict(self, state):
        self.seen = 0


class SavesNoJson(_Base):
    def state_dict(self):
        return {"seen": {self.seen}}


class OnlySaves(_Base):
    load_state_dict = None


class StringEnabled(_Base):
    def __init__(self):
        super().__init__()
        self.enabled = "yes"


@pytest.mark.parametrize(
    ("detector", "message"),
    [
        (FiresWhenDisabled(), "a disabled detector must never fire, but it returned"),
        (RecordsWhenDisabled(), "a disabled detector must record nothing, but enabled again it decides"),
        (SavesHalf(), "after a state round trip at query"),
        (SavesNoJson(), "state_dict() must return JSON data"),
        (OnlySaves(), "state_dict() and load_state_dict(state) must both be defined, or neither"),
        (StringEnabled(), "enabled must be a bool, actual value: 'yes'"),
    ],
    ids=lambda v: type(v).__name__ if not isinstance(v, str) else "",
)
def test_the_checker_checks_the_optional_members(detector, message):
    from progress_monitor import DetectorCheckError

    check_detector(_Base())
    with pytest.raises(DetectorCheckError, match=re.escape(message)):
        check_detector(detector)


# TimeBudget -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("queries", "plans", "fires"),
    [
        (3, [Plan(count=1)] * 3, []),  # exactly the budget: no
        (3, [Plan(count=1)] * 4, [3]),  # one more: fires, and keeps firing
        (3, [None, None, None, None, Plan()], [3, 4]),  # queries without an answer count too
        (1, [Plan(count=0), Plan(count=0)], [1]),
    ],
)
def test_time_budget_table(queries, plans, fires):
    from progress_monitor.detectors import TimeBudget

    det = TimeBudget(queries)
    assert [i for i, p in enumerate(plans) if det.update(i, p) is not None] == fires
    det.reset()  # the budget starts again
    assert all(det.update(i, None) is None for i in range(queries))


@given(st.integers(1, 50), st.lists(st.none() | st.builds(Plan, count=st.integers(0, 5)), max_size=50))
def test_time_budget_never_fires_within_its_budget(queries, plans):
    from progress_monitor.detectors import TimeBudget

    det = TimeBudget(queries)
    fired = [i for i, p in enumerate(plans) if det.update(i, p) is not None]
    assert fired == list(range(queries, len(plans)))


def test_a_stall_state_saved_before_confirm_loads_and_a_bad_run_is_refused():
    from progress_monitor import StateError

    det = ProgressStall({2: 4, 1: 3}, default=None, confirm=2)
    det.load_state_dict({"best": 2, "since": 3, "start": 0})  # no "pending": saved before confirm
    assert det.state_dict() == {"best": 2, "since": 3, "start": 0, "pending": []}
    assert det.update(4, Plan(count=1)) is None  # the run begins; the clock at 2 ticks to 4
    assert det.update(5, Plan(count=2)) is not None  # the run is broken: 5 queries at 2
    with pytest.raises(StateError, match=re.escape("progress_stall: bad saved state")):
        det.load_state_dict({"best": 2, "since": 3, "start": 0, "pending": [[4]]})
