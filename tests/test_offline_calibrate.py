"""Calibration: per-detector chains, their monotonicity, the split, the fitted stall detector, and the
false-alarm guarantee across seeds (Bonferroni over detectors and chains)."""

from __future__ import annotations

import math
import random
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import ConfigError, MonitorConfig, Plan, Point
from progress_monitor.detectors import DETECTORS, ProgressStallConfig, StallRecorder
from progress_monitor.detectors._stall import first_stall
from progress_monitor.offline import (
    CalibrationGrid,
    Episode,
    QueryRecord,
    allowed_false_alarms,
    build_chains,
    calibrate,
    has_rewinds,
    replay_episode,
    split_of,
)
from progress_monitor.offline._synthetic import synthetic_episode

GRID = CalibrationGrid(
    count_windows=(3, 4, 6),
    count_confirms=(2,),
    stagnation_windows=(4, 6, 8),
    stagnation_tolerances=(0, 1, 2),
)


def episode_of(plans, name="e", success=True):
    queries = tuple(QueryRecord(i, None, None, None, p, None, False) for i, p in enumerate(plans))
    return Episode(name, "-", "rollout", "t", success, None, queries)


def test_each_detector_has_its_own_chain_from_most_to_least_conservative():
    chains = build_chains(GRID, MonitorConfig())
    assert list(chains) == ["count_regression", "trajectory_stagnation"]
    (count,) = chains["count_regression"]
    assert [(c.window, c.confirm) for c in count] == [(6, 2), (4, 2), (3, 2)]
    (stagnation,) = chains["trajectory_stagnation"]
    assert [(c.window, c.tolerance) for c in stagnation] == [
        (8, 0.0),
        (6, 0.0),
        (6, 1.0),
        (4, 1.0),
        (4, 2.0),
    ]


def test_one_chain_per_confirm_and_windows_too_small_are_dropped():
    chains = build_chains(CalibrationGrid(count_windows=(2, 3, 5), count_confirms=(1, 2)), MonitorConfig())
    assert [sorted({c.window for c in chain}) for chain in chains["count_regression"]] == [[2, 3, 5], [3, 5]]
    with pytest.raises(
        ConfigError,
        match=re.escape("count_regression.window: no valid value with confirm=3, actual value: (3, 2)"),
    ):
        build_chains(CalibrationGrid(count_windows=(2, 3), count_confirms=(3,)), MonitorConfig())


def test_disabled_detectors_are_not_varied_and_other_settings_are_kept():
    chains = build_chains(GRID, MonitorConfig.preset("sprvla"))
    assert list(chains) == ["count_regression"]
    (chain,) = chains["count_regression"]
    assert [c.window for c in chain] == [6, 4, 3] and all(c.drop == 2 for c in chain)


@pytest.mark.parametrize(
    ("grid", "message"),
    [
        (dict(count_windows=()), "count_windows: must hold at least one value, actual value: ()"),
        (
            dict(stagnation_tolerances=(-1,)),
            "stagnation_tolerances: every value must be a number >= 0, actual value: (-1,)",
        ),
        (
            dict(values={"trajectory_stagnation": {"windw": (3,)}}),
            "trajectory_stagnation.windw: not a calibrated parameter; valid: window, tolerance, "
            "actual value: (3,)",
        ),
        (
            dict(values={"count_regression": {"window": ()}}),
            "count_regression.window: must hold at least one value, actual value: ()",
        ),
    ],
)
def test_grid_is_validated(grid, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        build_chains(CalibrationGrid(**grid), MonitorConfig())


@pytest.mark.parametrize(
    ("items", "expected"),
    [
        (["count_regression.window=3,4"], {"count_regression": {"window": (3, 4)}}),
        (["trajectory_stagnation.tolerance=0,1.5"], {"trajectory_stagnation": {"tolerance": (0, 1.5)}}),
        (["my.stall.scale=2.0,1"], {"my.stall": {"scale": (2.0, 1)}}),
    ],
)
def test_grid_parse(items, expected):
    assert CalibrationGrid.parse(items).values == expected


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("window=3", "grid: expected DETECTOR.PARAM=v1,v2,..., actual value: 'window=3'"),
        (
            "count_regression.window=",
            "grid: expected DETECTOR.PARAM=v1,v2,..., actual value: 'count_regression.window='",
        ),
        (
            "count_regression.window=3,x",
            "grid: values must be comma-separated numbers, actual value: 'count_regression.window=3,x'",
        ),
    ],
)
def test_grid_parse_errors(item, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        CalibrationGrid.parse([item])


def test_a_grid_entry_by_name_overrides_one_by_type():
    base = MonitorConfig(detectors=[{"type": "trajectory_stagnation", "name": "loose"}])
    grid = CalibrationGrid({"trajectory_stagnation": {"window": (4,)}, "loose": {"tolerance": (5,)}})
    (chain,) = build_chains(grid, base)["loose"]
    assert [(c.window, c.tolerance) for c in chain] == [(4, 5.0)]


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
    count_confidence=st.one_of(st.none(), st.sampled_from([0.05, 0.3, 0.5, 0.9, 1.0])),
    gripper_opening=st.one_of(st.none(), st.sampled_from([0.001, 0.002, 0.04, 0.078])),
)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.one_of(st.none(), plans), max_size=30))
def test_every_chain_of_every_registered_detector_is_monotone(sequence):
    """If a configuration fires on an episode, every less conservative one in its chain fires too."""
    episode = episode_of(sequence)
    grid = CalibrationGrid(count_confirms=(1, 2))
    base = MonitorConfig(detectors=[cls() for cls in DETECTORS.values() if not cls().fitted])
    for name, chains in build_chains(grid, base).items():
        for chain in chains:
            result = replay_episode(episode, {str(k): base.with_detectors([c]) for k, c in enumerate(chain)})
            fired = [result.first(str(k)) is not None for k in range(len(chain))]
            assert fired == sorted(fired), (name, fired)


counts = st.lists(st.one_of(st.none(), st.integers(0, 4)), max_size=40)


@settings(max_examples=150, deadline=None)
@given(
    counts,
    st.dictionaries(st.integers(0, 4), st.integers(1, 6)),
    st.one_of(st.none(), st.integers(1, 6)),
    st.integers(1, 3),
)
def test_stall_segments_give_the_detectors_first_firing(sequence, thresholds, default, confirm):
    """The fitted detector's one pass: a recorder's segments say exactly where any ProgressStall
    (with the recorder's debouncing) fires."""
    episode = episode_of([None if c is None else Plan(count=c) for c in sequence])
    recorder = StallRecorder(confirm=confirm)
    replay_episode(episode, {"rec": recorder})
    thresholds = {c: t if c == 0 else max(t, confirm) for c, t in thresholds.items()}
    default = None if default is None else max(default, confirm)
    config = ProgressStallConfig(thresholds=thresholds, default=default, confirm=confirm)
    fired = replay_episode(episode, {"stall": MonitorConfig(detectors=[config])}).first("stall")
    assert first_stall(recorder.segments, config.build()) == (None if fired is None else fired.query)


def test_stall_chain_is_fitted_to_the_longest_stall_of_the_profile_per_count():
    config = ProgressStallConfig()
    profile = [((2, (0, 1, 2)), (1, (3, 4, 5, 6, 7))), ((2, (0, 1, 2, 3, 4)), (0, (5,)))]
    chain = config.fit_chain(profile, {"scale": (1.0, 2.0)})
    assert [(c.thresholds, c.default) for c in chain] == [({0: 2, 1: 10, 2: 10}, 10), ({0: 1, 1: 5, 2: 5}, 5)]
    # a debounced stall keeps every limit above count 0 at its confirm at least, and its confirm
    debounced = ProgressStallConfig(confirm=6).fit_chain(profile, {"scale": (1.0, 0.5)})
    assert [(c.thresholds, c.confirm) for c in debounced] == [({0: 1, 1: 6, 2: 6}, 6)]
    assert config.fit_chain([], None) == ()
    with pytest.raises(
        ConfigError, match=re.escape("progress_stall.scale: every value must be a number > 0")
    ):
        config.fit_chain(profile, {"scale": (0,)})


def binomial_upper_quantile(n, p, tail):
    """The least q with P(Binomial(n, p) > q) <= tail."""
    cdf = 0.0
    for q in range(n + 1):
        cdf += math.comb(n, q) * p**q * (1 - p) ** (n - q)
        if 1 - cdf <= tail:
            return q
    return n


def jittery(rng, name, *, success, queries=None):
    """A success plans a trajectory that jitters by up to 3 px (so stagnation can fire falsely,
    more often the smaller the window and the larger the tolerance); its count reads 2 instead of 1
    now and then, and it takes 12-28 queries (so a stall limit can fire falsely). A failure is
    stuck: the same trajectory and count throughout, for 30 queries."""
    queries = queries or (rng.randint(12, 28) if success else 30)
    plans = []
    for _ in range(queries):
        x = 100 + (rng.randint(-3, 3) if success else 0)
        plans.append(Plan(count=1 + (rng.random() < 0.02), trajectory=(Point(x, 100),)))
    return episode_of(plans, name, success)


STAGNATION_GRID = {"window": (3, 4, 5, 6, 8), "tolerance": (0, 1, 2, 3)}


@pytest.mark.parametrize(
    ("alpha", "detectors", "grid", "successes", "seeds"),
    [
        pytest.param(
            0.1,
            ["trajectory_stagnation"],
            {"trajectory_stagnation": STAGNATION_GRID},
            19,
            300,
            id="one-detector",
        ),
        pytest.param(
            0.2,
            ["count_regression", "trajectory_stagnation"],
            {
                "count_regression": {"window": (4,), "confirm": (1, 2)},
                "trajectory_stagnation": STAGNATION_GRID,
            },
            19,
            120,
            id="bonferroni-two-detectors-three-chains",
        ),
        pytest.param(
            0.1,
            ["progress_stall"],
            {"progress_stall": {"scale": (1.0, 0.95, 0.9, 0.85, 0.8, 0.75, 0.7)}},
            39,
            150,
            id="fitted-stall",
        ),
    ],
)
def test_false_alarm_guarantee_holds_across_seeds(alpha, detectors, grid, successes, seeds):
    """P(new success flagged) <= alpha, over the calibration draw and the new rollout.

    Each seed draws a fresh calibration set (its successes and 2 failures) and one fresh success;
    the seeds are independent, so the number of flagged new successes is Binomial(seeds, p) with
    p <= alpha. We allow the 99.9% quantile of Binomial(seeds, alpha): a correct method fails this
    test with probability below 0.001, whatever the seeds, while a method whose real rate were
    twice alpha would pass it with probability below 0.04 (exact binomial sums).
    """
    base = MonitorConfig(detectors=[{"type": t} for t in detectors])
    flagged = infeasible = 0
    chosen = set()
    for seed in range(seeds):
        rng = random.Random(seed)
        calibration = [jittery(rng, f"s{i}", success=True) for i in range(successes)]
        calibration += [jittery(rng, f"f{i}", success=False) for i in range(2)]
        result = calibrate(calibration, alpha, base=base, grid=CalibrationGrid(grid), holdout=0.0, seed=seed)
        assert result.calibration_successes == successes
        new = jittery(rng, "new", success=True)
        if result.config is None:  # no configuration fits: nothing is monitored, nothing is flagged
            infeasible += 1
            continue
        chosen.add(result.config.model_dump_json())
        flagged += replay_episode(new, {"c": result.config}).first("c") is not None
    print(f"flagged {flagged} of {seeds - infeasible} new successes ({infeasible} infeasible), alpha={alpha}")
    assert flagged <= binomial_upper_quantile(seeds, alpha, 1e-3)
    # not vacuous: the budget is used (new successes are flagged) and the choice depends on the data
    assert flagged >= seeds * alpha / 10 and len(chosen) > 1 and infeasible < seeds // 4


def test_a_noisy_count_detector_no_longer_stops_the_search_for_a_tolerance():
    """The coupled-chain failure: the count flickers on every success, so no count window fits its
    budget; the stagnation detector is calibrated on its own and still catches every frozen arm."""
    rng = random.Random(3)

    def flickering(name, success):
        out = []
        for q in range(24):
            count = 1 + (q // 3) % 2  # 1, 1, 1, 2, 2, 2, ...: fires count regression every time
            x = 100 + (rng.randint(-3, 3) if success else rng.randint(-1, 1))
            out.append(Plan(count=count, trajectory=(Point(x, 100),)))
        return episode_of(out, name, success)

    episodes = [flickering(f"s{i}", True) for i in range(40)] + [
        flickering(f"f{i}", False) for i in range(20)
    ]
    result = calibrate(
        episodes, 0.1, holdout=0.0, grid=CalibrationGrid({"trajectory_stagnation": STAGNATION_GRID})
    )
    by_name = {d.name: d for d in result.detectors}
    assert not by_name["count_regression"].included
    assert by_name["trajectory_stagnation"].included
    assert result.calibration.recall >= 0.9 and result.calibration.false_alarm_rate <= 0.05
    assert result.config.count.enabled is False and result.config.stagnation.tolerance >= 1


def success_episode(i, counts):
    return episode_of([Plan(count=c) for c in counts], f"ep{i}", True)


def test_too_few_successes_is_infeasible_and_says_how_many_are_needed():
    result = calibrate([success_episode(i, [1, 1]) for i in range(8)], 0.1, grid=GRID, holdout=0.0)
    assert result.config is None and result.chosen == () and result.test is None
    assert result.notes == (
        "count_regression: 8 calibration successes are too few for alpha=0.1 over 2 detector(s) and "
        "1 chain(s): at least 19 are needed",
        "trajectory_stagnation: 8 calibration successes are too few for alpha=0.1 over 2 detector(s) and "
        "1 chain(s): at least 19 are needed",
    )


def test_budget_exceeded_everywhere_is_infeasible():
    eps = [success_episode(i, [1, 2, 2, 2, 2, 2, 2, 2]) for i in range(20)]
    result = calibrate(eps, 0.1, base=MonitorConfig.preset("sprvla"), grid=GRID, holdout=0.0)
    assert result.config is None
    assert result.notes == (
        "count_regression: even its most conservative configuration exceeds the false-alarm budget: "
        "at best 20 of 20 calibration successes flagged, 1 allowed",
    )


def test_unlabelled_episodes_are_skipped_and_the_test_split_is_reported():
    rng = random.Random(5)
    eps = [synthetic_episode(rng, f"e{i}", success=i % 3 != 0, queries=30) for i in range(90)]
    eps.append(Episode("u", "-", "rollout", "t", None, None, ()))
    result = calibrate(eps, 0.2, grid=GRID, holdout=0.3, seed=1)
    assert result.unlabelled == 1 and result.rewound == 0
    assert result.test is not None and result.test.episodes > 0
    assert result.calibration_successes + result.test.successes == 60
    summary = result.to_dict()
    assert summary["chosen"]["config"] == result.config.model_dump(mode="json")
    assert [d["chain_lengths"] for d in summary["detectors"]] == [[3], [5]]


def test_the_calibrated_config_is_the_base_with_the_kept_detectors_and_replays_as_measured():
    rng = random.Random(2)
    eps = [synthetic_episode(rng, f"e{i}", success=i % 3 != 0, queries=40) for i in range(150)]
    base = MonitorConfig(
        detectors=[{"type": "count_regression"}, {"type": "progress_stall"}], rewind={"steps": 5}
    )
    result = calibrate(eps, 0.2, base=base, holdout=0.3, seed=0)
    assert result.config is not None and result.config.rewind.steps == 5
    assert [d.type for d in result.config.detectors] == ["count_regression", "progress_stall"]
    for d in result.detectors:  # a detector not kept stays in the list, disabled
        assert result.config.detector(d.name).enabled is d.included
    # the combined metrics are those of replaying the calibrated config itself
    from progress_monitor.offline import MetricsAccumulator

    acc = MetricsAccumulator("x")
    for ep in eps:
        if split_of(ep.episode_id, 0, 0.3) == "test":
            first = replay_episode(ep, {"c": result.config}).first("c")
            acc.add(success=ep.success, first_detection=None if first is None else first.index, queries=40)
    got = acc.result()
    assert (got.flagged_failures, got.flagged_successes) == (
        result.test.flagged_failures,
        result.test.flagged_successes,
    )


def test_rewound_episodes_are_counted():
    decision = {"rewind_started": True}
    queries = (QueryRecord(0, None, None, None, Plan(count=1), decision, False),)
    rewound = Episode("r", "-", "rollout", "t", True, None, queries)
    assert has_rewinds(rewound) and not has_rewinds(success_episode(0, [1, 1]))
    result = calibrate([rewound, success_episode(1, [1])], 0.5, holdout=0.0)
    assert result.rewound == 1


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"alpha": 0.0}, "alpha: must be in (0, 1), actual value: 0.0"),
        ({"alpha": 0.1, "holdout": 1.0}, "holdout: must be in [0, 1), actual value: 1.0"),
        ({"alpha": 0.1, "profile": 1.0}, "profile: must be in (0, 1), actual value: 1.0"),
        (
            {"alpha": 0.1, "base": MonitorConfig(combine="all")},
            "combine: calibration combines detectors with 'any' only, actual value: 'all'",
        ),
        (
            {"alpha": 0.1, "base": MonitorConfig(count={"enabled": False}, stagnation={"enabled": False})},
            "detectors: no enabled detector, actual value: ['count_regression', 'trajectory_stagnation']",
        ),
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

    base = MonitorConfig(detectors=[{"type": "trajectory_stagnation"}, {"type": "progress_stall"}])
    result = calibrate(
        episodes(), 0.2, base=base, grid=GRID, holdout=0.2, seed=3, on_episode=processed.append
    )
    assert len(processed) == 60 and result.config is not None
