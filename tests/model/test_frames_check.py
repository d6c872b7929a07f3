"""Training refuses frames rendered otherwise than the model's ``render_samples`` says (and names both)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from spr_reference.demos.recording import DemoWriter
from spr_reference.model.errors import ModelError
from spr_reference.model.records import load_samples
from spr_reference.model.train import train

from ._helpers import TINY, tiny_train_config
from .conftest import _episode

QUIET = {"log": lambda _: None}


@pytest.fixture(scope="module")
def samples0_records(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Records of two synthetic demos whose frames were rendered without multisampling."""
    from spr_reference.curation import CurationPipeline, write_records

    episodes = [
        dataclasses.replace(ep, meta={**ep.meta, "render_samples": 0}) for ep in map(_episode, (0, 1))
    ]
    out = tmp_path_factory.mktemp("samples0")
    write_records(episodes, out, CurationPipeline(), settings={}, progress=False)
    return out


@pytest.mark.parametrize(
    ("trained", "records", "message"),
    [
        (None, "samples0", "the model config has render_samples: None (model.render_samples) but the "
         "sample's frames were rendered with 0"),
        (0, "plain", "the model config has render_samples: 0 (model.render_samples) but the sample's "
         "frames were rendered with None (`spr collect --render-samples`; None: the scene's own); set "
         "model.render_samples to the demos' value, or curate the demo file again (records curated by "
         "an earlier version carry no value, whatever their frames)"),
        (4, "samples0", "has render_samples: 4 (model.render_samples) but the sample's frames were "
         "rendered with 0"),
    ],
)  # fmt: skip
def test_other_frames_are_refused_naming_both_values(
    tmp_path: Path, samples0_records: Path, records_dir: Path, trained: int | None, records: str, message: str
) -> None:
    samples = load_samples(samples0_records if records == "samples0" else records_dir)[:8]
    config = tiny_train_config(model=TINY.model_copy(update={"render_samples": trained}), steps=1)
    with pytest.raises(ModelError, match=re.escape(message)):
        train(samples, config, tmp_path, **QUIET)
    assert not (tmp_path / "model.safetensors").exists()


def test_the_same_frames_train(tmp_path: Path, samples0_records: Path) -> None:
    samples = load_samples(samples0_records)
    assert {s.meta["render_samples"] for s in samples} == {0}
    config = tiny_train_config(model=TINY.model_copy(update={"render_samples": 0}), steps=1)
    assert train(samples[:16], config, tmp_path, **QUIET).model_path.is_file()


def test_a_demo_files_multisamples_reach_the_episodes(tmp_path: Path) -> None:
    from spr_reference.curation.hdf5 import read_hdf5_episodes

    n = 4
    obs = {"eef_pos": np.zeros((n, 3)), "eef_quat": np.zeros((n, 4)), "gripper_qpos": np.zeros((n, 2)),
           "joint_pos": np.zeros((n, 7)), "grip_pixel": np.zeros((n, 2), np.int16),
           "agentview_image": np.zeros((n, 8, 8, 3), np.uint8)}  # fmt: skip
    for name, config in (
        ("samples0", {"render_samples": 0}),
        ("default", {"render_samples": None}),
        ("old", None),
    ):
        env_args = {} if config is None else {"config": config}
        with DemoWriter(tmp_path / f"{name}.hdf5", task="lift", instruction="lift", env_args=env_args) as w:
            w.add(np.zeros((n, 4)), np.zeros((n, 7)), obs, success=True, init_state=0, instruction="lift")
    (ep,) = read_hdf5_episodes(tmp_path / "samples0.hdf5")
    assert ep.meta["render_samples"] == 0
    for name in ("default", "old"):  # the scene's own frames leave the records as they always were
        (ep,) = read_hdf5_episodes(tmp_path / f"{name}.hdf5")
        assert "render_samples" not in ep.meta
