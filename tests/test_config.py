"""MonitorConfig and presets: validation messages, JSON round trip, the preset registry."""

from __future__ import annotations

import json
import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from progress_monitor import PRESETS, ConfigError, MonitorConfig


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"count": {"window": 1}},
            "count.window: Input should be greater than or equal to 2, actual value: 1",
        ),
        ({"count": {"window": 3, "confirm": 3}}, "count: Value error, window (3) must be >= confirm + 1 (4)"),
        (
            {"stagnation": {"tolerance": -0.5}},
            "stagnation.tolerance: Input should be greater than or equal to 0, actual value: -0.5",
        ),
        (
            {"rewind": {"steps": 0}},
            "rewind.steps: Input should be greater than or equal to 1, actual value: 0",
        ),
        (
            {"rewind": {"instruction": ""}},
            "rewind.instruction: String should have at least 1 character, actual value: ''",
        ),
        ({"combine": "xor"}, "combine: Input should be 'any' or 'all', actual value: 'xor'"),
        ({"windows": 4}, "windows: Extra inputs are not permitted, actual value: 4"),
        (
            {"count": {"on_missing": "hold"}},
            "count.on_missing: Input should be 'skip' or 'reset', actual value: 'hold'",
        ),
    ],
)
def test_config_errors_name_field_and_value(data, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        MonitorConfig.model_validate(data)


def test_config_error_from_constructor_and_json():
    with pytest.raises(ConfigError, match=re.escape("rewind.cooldown")):
        MonitorConfig(rewind={"cooldown": -1})
    with pytest.raises(ConfigError, match=re.escape("stagnation.window")):
        MonitorConfig.model_validate_json('{"stagnation": {"window": 0}}')


def test_config_is_frozen():
    cfg = MonitorConfig()
    with pytest.raises(ValueError, match="frozen"):
        cfg.combine = "all"


def test_defaults_equal_the_paper_preset():
    assert MonitorConfig() == MonitorConfig.preset("paper")


def test_sprvla_preset_matches_public_rules():
    cfg = MonitorConfig.preset("sprvla")
    assert (cfg.count.window, cfg.count.confirm, cfg.count.rise, cfg.count.drop) == (4, 2, 1, 2)
    assert not cfg.stagnation.enabled
    assert cfg.rewind.steps == 3


def test_unknown_preset_lists_valid_names():
    with pytest.raises(
        ConfigError,
        match=re.escape("preset: unknown preset; valid names: paper, sprvla, actual value: 'papr'"),
    ):
        MonitorConfig.preset("papr")


def test_from_file(tmp_path):
    path = tmp_path / "cfg.json"
    cfg = MonitorConfig(stagnation={"tolerance": 3})
    path.write_text(cfg.model_dump_json())
    assert MonitorConfig.from_file(path) == cfg
    with pytest.raises(ConfigError, match="cannot read config file"):
        MonitorConfig.from_file(tmp_path / "missing.json")


configs = st.builds(
    MonitorConfig,
    count=st.fixed_dictionaries(
        {
            "window": st.integers(3, 10),
            "confirm": st.integers(1, 2),
            "rise": st.integers(1, 3),
            "drop": st.one_of(st.none(), st.integers(1, 4)),
            "on_missing": st.sampled_from(["skip", "reset"]),
            "enabled": st.booleans(),
        }
    ),
    stagnation=st.fixed_dictionaries(
        {"window": st.integers(2, 20), "tolerance": st.floats(0, 20), "enabled": st.booleans()}
    ),
    rewind=st.fixed_dictionaries(
        {
            "steps": st.integers(1, 6),
            "cooldown": st.integers(0, 5),
            "max_rewinds": st.one_of(st.none(), st.integers(0, 5)),
            "mode": st.sampled_from(["instruction", "reverse_replay"]),
            "instruction": st.text(min_size=1, max_size=40).filter(str.strip),  # blank ones are refused
        }
    ),
    combine=st.sampled_from(["any", "all"]),
    parse=st.sampled_from(["strict", "lenient"]),
)


@given(configs)
def test_configs_round_trip_through_json(cfg):
    assert MonitorConfig.model_validate_json(cfg.model_dump_json()) == cfg
    assert MonitorConfig.model_validate(json.loads(cfg.model_dump_json())) == cfg


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_round_trip(name):
    cfg = MonitorConfig.preset(name)
    assert MonitorConfig.model_validate_json(cfg.model_dump_json()) == cfg


# The open set of detectors --------------------------------------------------------------------


def test_the_legacy_sections_are_a_two_detector_list():
    cfg = MonitorConfig(count={"window": 5}, stagnation={"tolerance": 2})
    assert [(d.type, d.detector_name) for d in cfg.detectors] == [
        ("count_regression", "count_regression"),
        ("trajectory_stagnation", "trajectory_stagnation"),
    ]
    assert cfg.count.window == 5 and cfg.stagnation.tolerance == 2
    same = MonitorConfig(
        detectors=[
            {"type": "count_regression", "window": 5},
            {"type": "trajectory_stagnation", "tolerance": 2},
        ]
    )
    assert same == cfg
    assert MonitorConfig(count={"window": 5}).stagnation == MonitorConfig().stagnation  # the other defaults


def test_a_saved_config_of_the_first_format_loads_unchanged(tmp_path):
    old = (
        '{"count": {"enabled": true, "window": 4, "confirm": 2, "rise": 1, "drop": 2, "on_missing": "skip"}, '
        '"stagnation": {"enabled": false, "window": 8, "tolerance": 0.0, "on_missing": "skip"}, '
        '"rewind": {"enabled": true, "mode": "instruction", "instruction": "return to initial position", '
        '"steps": 3, "cooldown": 0, "max_rewinds": null, "replay_horizon": 24, "replay_gripper": "hold"}, '
        '"combine": "any", "parse": "lenient"}'
    )
    path = tmp_path / "old.json"
    path.write_text(old)
    assert MonitorConfig.from_file(path) == MonitorConfig.preset("sprvla")


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"detectors": [{"type": "stal"}]},
            "detectors.0.type: valid names: approach_stall, count_confidence, count_regression, "
            "debounced_count_regression, empty_grasp, progress_stall, time_budget, trajectory_stagnation, "
            "actual value: 'stal'",
        ),
        (
            {"detectors": [{"window": 3}]},
            "detectors.0.type: missing; valid names: approach_stall, count_confidence, count_regression, "
            "debounced_count_regression, empty_grasp, progress_stall, time_budget, trajectory_stagnation, "
            "actual value: None",
        ),
        (
            {"detectors": [{"type": "progress_stall"}, {"type": "count_regression", "window": 1}]},
            "detectors.1.window: Input should be greater than or equal to 2, actual value: 1",
        ),
        (
            {"detectors": [{"type": "count_regression", "windw": 3}]},
            "detectors.0.windw: Extra inputs are not permitted, actual value: 3",
        ),
        ({"detectors": [3]}, "detectors.0: a detector must be an object with a 'type', actual value: 3"),
        (
            {"detectors": [{"type": "progress_stall"}, {"type": "progress_stall"}]},
            "config: Value error, detector names must be unique, 'progress_stall' appears twice: "
            "give each a name",
        ),
        (
            {"count": {}, "detectors": []},
            "count: give the detectors as a 'detectors' list or as count/stagnation, not both, "
            "actual value: {}",
        ),
    ],
)
def test_detector_list_errors_name_the_entry(data, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        MonitorConfig.model_validate(data)


def test_names_make_two_detectors_of_one_type_and_name_their_anomalies():
    from progress_monitor import Plan, ProgressMonitor

    cfg = MonitorConfig(
        detectors=[
            {"type": "progress_stall", "name": "fast", "default": 2},
            {"type": "progress_stall", "name": "slow", "default": 5},
        ]
    )
    monitor = ProgressMonitor(cfg)
    monitor.reset("t")
    fired = [d.anomaly.detector for d in (monitor.step(Plan(count=1)) for _ in range(3)) if d.anomaly]
    assert fired == ["fast"]
    assert cfg.detector("slow").default == 5
    with pytest.raises(KeyError, match=re.escape("no detector named 'x'; detectors: fast, slow")):
        cfg.detector("x")


def test_an_empty_detector_list_never_fires():
    from progress_monitor import Plan, ProgressMonitor

    monitor = ProgressMonitor(MonitorConfig(detectors=[]))
    monitor.reset("t")
    assert not any(monitor.step(Plan(count=c)).anomaly for c in [1, 2, 2, 3, 3, 3])


def test_the_registry_lists_valid_names_on_a_bad_one():
    from progress_monitor.detectors import DETECTORS, detector_type

    assert list(DETECTORS) == [
        "count_regression",
        "trajectory_stagnation",
        "progress_stall",
        "debounced_count_regression",
        "count_confidence",
        "time_budget",
        "approach_stall",
        "empty_grasp",
    ]
    with pytest.raises(
        KeyError, match=re.escape("unknown detector type 'x'; valid names: approach_stall, count_confidence,")
    ):
        detector_type("x")


detector_entries = st.one_of(
    st.fixed_dictionaries(
        {
            "type": st.just("progress_stall"),
            "thresholds": st.dictionaries(st.integers(0, 5), st.integers(1, 40)),
            "default": st.one_of(st.none(), st.integers(1, 40)),
        }
    ),
    st.fixed_dictionaries(
        {
            "type": st.just("debounced_count_regression"),
            "window": st.integers(4, 9),
            "smooth": st.integers(1, 7),
        }
    ),
    st.fixed_dictionaries(
        {"type": st.just("count_confidence"), "threshold": st.floats(0.01, 1), "window": st.integers(1, 6)}
    ),
    st.fixed_dictionaries({"type": st.just("count_regression"), "window": st.integers(3, 8)}),
    st.fixed_dictionaries({"type": st.just("trajectory_stagnation"), "tolerance": st.floats(0, 9)}),
)


@given(st.lists(detector_entries, max_size=5, unique_by=lambda d: d["type"]))
def test_detector_lists_round_trip_through_json(entries):
    cfg = MonitorConfig(detectors=entries)
    assert MonitorConfig.model_validate_json(cfg.model_dump_json()) == cfg
    assert [d.type for d in cfg.detectors] == [e["type"] for e in entries]


def test_every_registered_detector_builds_and_passes_the_checker():
    from progress_monitor import check_detector
    from progress_monitor.detectors import DETECTORS

    for name, cls in DETECTORS.items():
        detector = cls().build()
        assert detector.name == name
        check_detector(detector)
