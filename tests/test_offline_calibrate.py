"""Calibration: the chains, their monotonicity, the split, and the false-alarm guarantee across seeds."""

from __future__ import annotations

import math
import random
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import ConfigError, MonitorConfig, Plan, Point
from progress_monitor.offline import (
    CalibrationGrid,
    Episode,
    QueryRecord,
    allowed_false_alarms,
    build_chains,
    calibrate,
    replay_episode,
    split_of,
)
from progress_monitor.offline.synthetic import synthetic_episode

GRID = CalibrationGrid(
    count_windows=(3, 4, 6),
    count_confirms=(2,),
    stagnation_windows=(4, 6, 8),
    stagnation_tolerances=(0, 1, 2),
)


def params(config):
    return (config.count.window, config.count.confirm, config.stagnation.window, config.stagnation.tolerance)


def test_chain_runs_from_most_to_least_conservative_one_notch_at_a_time():
    (chain,) = build_chains(GRID, MonitorConfig())
    assert [params(c) for c in chain] == [
        (6, 2, 8, 0.0),
        (4, 2, 8, 0.0),
        (4, 2, 6, 0.0),
        (4, 2, 6, 1.0),
        (3, 2, 6, 1.0),
        (3, 2, 4, 1.0),
        (3, 2, 4, 2.0),
    ]
    for c in chain:  # everything else comes from the base config
        assert c.rewind == MonitorConfig().rewind


def test_one_chain_per_confirm_and_windows_too_small_are_dropped():
    chains = build_chains(CalibrationGrid(count_windows=(2, 3, 5), count_confirms=(1, 2)), MonitorConfig())
    assert [sorted({c.count.window for c in chain}) for chain in chains] == [[2, 3, 5], [3, 5]]
    with pytest.raises(ConfigError, match=re.escape("count_windows: no window >= confirm + 1 = 4")):
        build_chains(CalibrationGrid(count_windows=(2, 3), count_confirms=(3,)), MonitorConfig())


def test_disabled_detectors_are_not_varied():
    (chain,) = build_chains(GRID, MonitorConfig.preset("sprvla"))
    assert [params(c)[0] for c in chain] == [6, 4, 3]
    assert all(not c.stagnation.enabled and c.count.drop == 2 for c in chain)


@pytest.mark.parametrize(
    ("field", "grid", "message"),
    [
        (
            "count_windows",
            dict(count_windows=()),
            "count_windows: must hold at least one value, actual value: ()",
        ),
        (
            "stagnation_tolerances",
            dict(stagnation_tolerances=(-1,)),
            "stagnation_tolerances: every value must be a number >= 0, actual value: (-1,)",
        ),
    ],
)
def test_grid_is_validated(field, grid, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        CalibrationGrid(**grid)


@pytest.mark.parametrize(
    ("alpha", "n", "allowed"),
    [(0.1, 8, -1), (0.1, 9, 0), (0.1, 18, 0), (0.1, 19, 1), (0.05, 19, 0), (0.2, 4, 0), (0.29, 99, 28)],
)
def test_allowed_false_alarms(alpha, n, allowed):
    assert allowed_false_alarms(alpha, n) == allowed


def test_split_is_seeded_deterministic_and_about_the_holdout():
    ids = [f"ep{i}" for i in range(2000)]
    first = [split_of(i, 7, 0.3) for i in ids]
    assert first == [split_of(i, 7, 0.3) for i in ids]
    assert first != [split_of(i, 8, 0.3) for i in ids]
    assert 0.26 < first.count("test") / len(ids) < 0.34
    assert {split_of(i, 7, 0.0) for i in ids} == {"calibration"}


plans = st.builds(
    Plan,
    count=st.one_of(st.none(), st.integers(0, 3)),
    trajectory=st.lists(st.tuples(st.integers(10, 12), st.integers(10, 12)), min_size=1, max_size=2).map(
        lambda ps: tuple(Point(*p) for p in ps)
    ),
)


@settings(max_examples=120, deadline=None)
@given(st.lists(st.one_of(st.none(), plans), max_size=30))
def test_every_chain_is_monotone(sequence):
    """If a configuration fires on an episode, every less conservative one in its chain fires too."""
    queries = tuple(QueryRecord(i, None, None, None, p, None, False) for i, p in enumerate(sequence))
    episode = Episode("e", "-", "rollout", "t", True, None, queries)
    for chain in build_chains(CalibrationGrid(count_confirms=(1, 2)), MonitorConfig()):
        result = replay_episode(episode, {str(k): c for k, c in enumerate(chain)})
        fired = [result.first(str(k)) is not None for k in range(len(chain))]
        assert fired == sorted(fired), fired


def binomial_upper_quantile(n, p, tail):
    """The least q with P(Binomial(n, p) > q) <= tail."""
    cdf = 0.0
    for q in range(n + 1):
        cdf += math.comb(n, q) * p**q * (1 - p) ** (n - q)
        if 1 - cdf <= tail:
            return q
    return n


def jittery(rng, name, *, success, queries=20):
    """A success plans a trajectory that jitters by up to 3 px (so stagnation can fire falsely,
    more often the smaller the window and the larger the tolerance); its count reads 2 instead of 1
    now and then. A failure is stuck: the same trajectory throughout."""
    plans = []
    for _ in range(queries):
        x = 100 + (rng.randint(-3, 3) if success else 0)
        plans.append(Plan(count=1 + (rng.random() < 0.02), trajectory=(Point(x, 100),)))
    queries = tuple(QueryRecord(q, None, None, None, p, None, False) for q, p in enumerate(plans))
    return Episode(name, "-", "rollout", "t", success, None, queries)


@pytest.mark.parametrize(
    ("alpha", "confirms", "seeds"),
    [
        pytest.param(0.1, None, 300, id="one-chain-stagnation-only"),
        pytest.param(0.2, (1, 2), 120, id="bonferroni-two-chains"),
    ],
)
def test_false_alarm_guarantee_holds_across_seeds(alpha, confirms, seeds):
    """P(new success flagged) <= alpha, over the calibration draw and the new rollout.

    Each seed draws a fresh calibration set (19 successes, 2 failures) and one fresh success; the
    seeds are independent, so the number of flagged new successes is Binomial(seeds, p) with
    p <= alpha. We allow the 99.9% quantile of Binomial(seeds, alpha): a correct method fails this
    test with probability below 0.001, whatever the seeds, while a method whose real rate were
    twice alpha would pass it with probability below 0.04 (exact binomial sums, 300 and 120 seeds).
    """
    base = MonitorConfig(count={"enabled": confirms is not None})
    grid = CalibrationGrid(
        count_windows=(4,),
        count_confirms=confirms or (2,),
        stagnation_windows=(3, 4, 5, 6, 8),
        stagnation_tolerances=(0, 1, 2, 3),
    )
    flagged = infeasible = 0
    chosen_positions = set()
    for seed in range(seeds):
        rng = random.Random(seed)
        calibration = [jittery(rng, f"s{i}", success=True) for i in range(19)]
        calibration += [jittery(rng, f"f{i}", success=False) for i in range(2)]
        result = calibrate(calibration, alpha, base=base, grid=grid, holdout=0.0, seed=seed)
        assert result.calibration_successes == 19
        new = jittery(rng, "new", success=True)
        if result.config is None:  # no configuration fits: nothing is monitored, nothing is flagged
            infeasible += 1
            continue
        chosen_positions.add(result.chosen.position)
        flagged += replay_episode(new, {"c": result.config}).first("c") is not None
    print(f"flagged {flagged} of {seeds - infeasible} new successes ({infeasible} infeasible), alpha={alpha}")
    assert flagged <= binomial_upper_quantile(seeds, alpha, 1e-3)
    # not vacuous: the budget is used (new successes are flagged) and the choice depends on the data
    assert flagged >= seeds * alpha / 4 and len(chosen_positions) > 1 and infeasible < seeds // 4


def success_episode(i, counts):
    queries = tuple(
        QueryRecord(q, None, None, None, Plan(count=c), None, False) for q, c in enumerate(counts)
    )
    return Episode(f"ep{i}", "-", "rollout", "t", True, None, queries)


def test_too_few_successes_is_infeasible_and_says_how_many_are_needed():
    result = calibrate([success_episode(i, [1, 1]) for i in range(8)], 0.1, grid=GRID, holdout=0.0)
    assert result.config is None and result.chosen is None and result.test is None
    assert result.notes == (
        "8 calibration successes are too few for alpha=0.1 over 1 chain(s): at least 9 are needed",
    )


def test_budget_exceeded_everywhere_is_infeasible():
    eps = [success_episode(i, [1, 2, 2, 2, 2, 2, 2, 2]) for i in range(20)]
    result = calibrate(eps, 0.1, grid=GRID, holdout=0.0)
    assert result.config is None
    assert result.notes[0].endswith("at best 20 of 20 calibration successes flagged, 1 allowed")


def test_unlabelled_episodes_are_skipped_and_the_test_split_is_reported():
    rng = random.Random(5)
    eps = [synthetic_episode(rng, f"e{i}", success=i % 3 != 0, queries=30) for i in range(90)]
    eps.append(Episode("u", "-", "rollout", "t", None, None, ()))
    result = calibrate(eps, 0.2, grid=GRID, holdout=0.3, seed=1)
    assert result.unlabelled == 1
    assert result.test is not None and result.test.episodes > 0
    assert result.calibration_successes + result.test.successes == 60
    summary = result.to_dict()
    assert summary["chosen"]["config"] == result.config.model_dump(mode="json")
    assert summary["chain_lengths"] == [7]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"alpha": 0.0}, "alpha: must be in (0, 1), actual value: 0.0"),
        ({"alpha": 0.1, "holdout": 1.0}, "holdout: must be in [0, 1), actual value: 1.0"),
    ],
)
def test_bad_arguments(kwargs, message):
    alpha = kwargs.pop("alpha")
    with pytest.raises(ConfigError, match=re.escape(message)):
        calibrate([], alpha, **kwargs)


def test_calibrate_consumes_a_generator_one_episode_at_a_time():
    """Episode i is only drawn after episode i-1 was fully processed (never materialised first)."""
    processed = []

    def episodes():
        rng = random.Random(0)
        for i in range(60):
            assert len(processed) == i  # every earlier episode is done before the next is made
            yield jittery(rng, f"e{i}", success=i % 4 != 0)

    result = calibrate(episodes(), 0.2, grid=GRID, holdout=0.2, seed=3, on_episode=processed.append)
    assert len(processed) == 60 and result.config is not None
