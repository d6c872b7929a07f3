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
    assert MonitorConfig.from_file("preset:sprvla") == MonitorConfig.preset("sprvla")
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
            "instruction": st.text(min_size=1, max_size=40),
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
