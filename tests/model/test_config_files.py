"""Training config files: a ``base`` file under a config's own values, and errors naming the file."""

from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from spr_reference.model.config import CONFIGS, load_train_config
from spr_reference.model.errors import ModelError


def _write(path, values) -> str:
    path.write_text(json.dumps(values))
    return str(path)


def test_a_config_takes_its_base_and_overrides_nested_values_key_by_key(tmp_path):
    _write(tmp_path / "base.json", {"model": {"image_size": 96, "grid": 6, "wrist": True}, "steps": 10})
    config = load_train_config(_write(tmp_path / "c.json", {"base": "base.json", "model": {"grid": 4}}))
    assert (config.model.image_size, config.model.grid, config.model.wrist, config.steps) == (96, 4, True, 10)


def test_bases_chain_and_the_nearest_file_wins(tmp_path):
    _write(tmp_path / "a.json", {"steps": 1, "lr": 0.5})
    _write(tmp_path / "b.json", {"base": "a.json", "steps": 2})
    config = load_train_config(_write(tmp_path / "c.json", {"base": "b.json", "seed": 3}))
    assert (config.steps, config.lr, config.seed) == (2, 0.5, 3)


def test_the_shipped_configs_built_on_the_libero_object_one_differ_from_it_only_where_they_say():
    base = load_train_config(CONFIGS / "libero_object_fast.json").model_dump()
    for name in ("stack", "libero_spatial", "libero_10"):
        own = json.loads((CONFIGS / f"{name}.json").read_text())
        assert own.pop("base") == "libero_object_fast.json"
        config = load_train_config(CONFIGS / f"{name}.json").model_dump()
        changed = {k for k in config if config[k] != base[k]}
        assert changed == set(own), name
        assert config["model"]["max_instruction_tokens"] == own["model"]["max_instruction_tokens"]


@pytest.mark.parametrize(
    ("files", "message"),
    [
        ({"c.json": {"base": "gone.json"}}, "its base '{d}/gone.json' does not exist"),
        ({"c.json": {"base": 3}}, "'base' must be a file name, not 3"),
        ({"c.json": {"base": "b.json"}, "b.json": {"base": "c.json"}}, "its bases form a cycle"),
        ({"c.json": {"base": "b.json"}, "b.json": [1]}, "b.json': a JSON object is needed, not list"),
        ({"c.json": {"base": "b.json"}, "b.json": {"stepz": 1}}, "stepz"),
    ],
)
def test_a_bad_base_is_refused_naming_the_file(tmp_path, files, message):
    for name, values in files.items():
        _write(tmp_path / name, values)
    with pytest.raises(ModelError, match="bad training config") as err:
        load_train_config(tmp_path / "c.json")
    assert message.format(d=tmp_path) in str(err.value)


@given(
    base=st.dictionaries(st.sampled_from(["steps", "seed", "batch_size"]), st.integers(1, 9)),
    over=st.dictionaries(st.sampled_from(["steps", "seed", "batch_size"]), st.integers(1, 9)),
)
def test_own_values_always_win_over_the_base(tmp_path_factory, base, over):
    folder = tmp_path_factory.mktemp("cfg")
    _write(folder / "base.json", base)
    config = load_train_config(_write(folder / "c.json", {"base": "base.json", **over}))
    for key in ("steps", "seed", "batch_size"):
        expected = over.get(key, base.get(key, getattr(load_train_config(None), key)))
        assert getattr(config, key) == expected
