"""Depth codes and wrist frames from curated records: loading, training, answering; clear mismatch errors."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from progress_monitor import parse_plan
from spr_reference.eval.episode import _needs_wrist
from spr_reference.model.checkpoint_files import checkpoint_model_config
from spr_reference.model.errors import ModelError
from spr_reference.model.grammar import AnswerSpec
from spr_reference.model.policy import SPRPolicy
from spr_reference.model.records import load_samples
from spr_reference.model.train import train

from ._helpers import TINY, tiny_train_config
from .conftest import _episode

QUIET = {"log": lambda _: None}
GRID = 10


def depth_config(depth_tokens: int = GRID * GRID, wrist: bool = True, **update: object):
    answer = AnswerSpec(chunk=2, depth_tokens=depth_tokens)
    model = TINY.model_copy(update={"wrist": wrist, "answer": answer, "max_answer_tokens": 320})
    return tiny_train_config(model=model, **update)


@pytest.fixture(scope="module")
def depth_records(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Records of two synthetic demos with depth maps and wrist frames (32 px)."""
    from spr_reference.curation import CurationPipeline, write_records

    episodes = []
    for seed in (0, 1):
        ep = _episode(seed)
        rng = np.random.default_rng(seed)
        depth = rng.uniform(0.4, 2.0, size=(ep.length, 32, 32)).astype(np.float32)
        wrist = rng.integers(0, 255, size=(ep.length, 32, 32, 3), dtype=np.uint8)
        episodes.append(dataclasses.replace(ep, depth=depth, wrist_frames=wrist))
    out = tmp_path_factory.mktemp("depth_records")
    write_records(episodes, out, CurationPipeline(), settings={}, progress=False)
    return out


def test_load_samples_fills_wrist_images_and_depth(depth_records: Path, records_dir: Path) -> None:
    from spr_reference.curation import RecordDataset

    samples = load_samples(depth_records)
    ds = RecordDataset(depth_records)
    assert len(samples) == len(ds)
    for i in (0, len(ds) // 2, len(ds) - 1):
        assert samples[i].wrist_image is not None and samples[i].wrist_image.shape == (32, 32, 3)
        np.testing.assert_array_equal(samples[i].wrist_image, ds[i].wrist_image)
        assert samples[i].plan.depth == ds[i].plan.depth and len(samples[i].plan.depth) == GRID * GRID
    old = load_samples(records_dir)  # a folder without depth or wrist frames still loads
    assert all(s.wrist_image is None and s.plan.depth is None for s in old)


def test_a_depth_and_wrist_model_trains_and_answers_with_depth_codes(
    tmp_path: Path, depth_records: Path
) -> None:
    samples = load_samples(depth_records)
    result = train(samples, depth_config(steps=3), tmp_path, **QUIET)
    policy = SPRPolicy.from_checkpoint(result.model_path)
    out = policy(SimpleNamespace(image=samples[0].image, wrist_image=samples[0].wrist_image), "lift")
    assert out.plan.depth is not None and len(out.plan.depth) == GRID * GRID
    assert all(0 <= c <= 127 for c in out.plan.depth)
    assert parse_plan(out.text, action_decoder=policy.decoder) == out.plan
    # the evaluation reads the wrist need from the header alone (no torch), and renders the wrist camera
    assert checkpoint_model_config(result.model_path)["wrist"] is True
    assert _needs_wrist(str(result.model_path)) and not _needs_wrist("expert")


def test_a_file_that_is_no_checkpoint_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "x.safetensors"
    bad.write_bytes(b"\xff" * 16)
    with pytest.raises(ValueError, match=re.escape(f"{str(bad)!r} is not a checkpoint with a model config")):
        checkpoint_model_config(bad)


def test_the_model_config_is_read_once_per_file_version(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each episode asks for the config; the header is read again only when the file changed."""
    import os

    import torch
    from safetensors.torch import save_file

    path = tmp_path / "m.safetensors"
    save_file({"w": torch.zeros(1)}, str(path), metadata={"config": '{"wrist": true}'})
    opened: list[Path] = []
    real_open = Path.open
    monkeypatch.setattr(Path, "open", lambda self, *a, **k: opened.append(self) or real_open(self, *a, **k))
    first = checkpoint_model_config(path)
    first["wrist"] = False  # the caller's copy: the cache keeps what the file says
    assert checkpoint_model_config(path) == {"wrist": True} and opened == [path]
    save_file({"w": torch.zeros(2)}, str(path), metadata={"config": '{"wrist": false, "grid": 4}'})
    os.utime(path, ns=(1, 1))  # another version of the file, even within the clock's resolution
    assert checkpoint_model_config(path) == {"wrist": False, "grid": 4} and opened == [path, path]
    path.unlink()
    with pytest.raises(ValueError, match=re.escape(f"{str(path)!r} is not a checkpoint with a model config")):
        checkpoint_model_config(path)


NO_DEPTH = "(curate demos recorded with `spr collect --depth`)"
NO_WRIST = "the model config has wrist: true but the sample has no wrist image"


@pytest.mark.parametrize(
    ("depth_tokens", "records", "message"),
    [
        (16, "depth", "expects 16 depth codes (model.answer.depth_tokens), the sample's plan has 100"),
        (
            100,
            "plain",
            f"expects 100 depth codes (model.answer.depth_tokens), the sample's plan has 0 {NO_DEPTH}",
        ),
        (0, "plain", NO_WRIST),
    ],
)
def test_mismatches_name_expected_and_actual(
    tmp_path: Path, depth_records: Path, records_dir: Path, depth_tokens: int, records: str, message: str
) -> None:
    samples = load_samples(records_dir if records == "plain" else depth_records)
    with pytest.raises(ModelError, match=re.escape(message)):
        train(samples[:8], depth_config(depth_tokens, steps=1), tmp_path, **QUIET)


def test_a_model_without_depth_tokens_ignores_depth_codes(tmp_path: Path, depth_records: Path) -> None:
    samples = load_samples(depth_records)[:16]
    result = train(samples, depth_config(0, wrist=False, steps=1), tmp_path, **QUIET)
    out = SPRPolicy.from_checkpoint(result.model_path)(samples[0].image, "lift")
    assert out.plan.depth is None
