"""Training lowers the loss; variants train; resume continues; checkpoints reload or fail clearly."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from spr_reference.model.checkpoint import export_checkpoint, load_checkpoint, save_checkpoint
from spr_reference.model.config import AugmentConfig
from spr_reference.model.data import Sample
from spr_reference.model.decoding import greedy_decode
from spr_reference.model.errors import CheckpointError, ModelError
from spr_reference.model.grammar import Grammar
from spr_reference.model.records import load_samples
from spr_reference.model.train import latest_checkpoint, train

from ._helpers import tiny_train_config

QUIET = {"log": lambda _: None}


def test_a_few_steps_reduce_the_loss(tmp_path: Path, samples: list[Sample]) -> None:
    config = tiny_train_config(steps=30, batch_size=16, val_fraction=0.0, lr=1e-2, checkpoint_every=100)
    result = train(samples[:16], config, tmp_path, **QUIET)
    assert np.mean(result.losses[-5:]) < 0.75 * np.mean(result.losses[:3])
    assert result.model_path.is_file()


@pytest.mark.parametrize("variant", ["full", "no_rewind", "no_semantics", "baseline"])
def test_every_variant_trains_on_curated_records(tmp_path: Path, records_dir: Path, variant: str) -> None:
    result = train(load_samples(records_dir), tiny_train_config(variant=variant, steps=2), tmp_path, **QUIET)
    ckpt = load_checkpoint(result.model_path)
    assert ckpt.info["variant"] == variant
    assert set(result.metrics) >= {"token_accuracy", "count_accuracy", "point_error_px", "action_error"}
    fields = ckpt.config.answer.fields()
    assert fields == {
        "baseline": ("traj", "actions"),
        "no_semantics": ("count", "positions", "traj", "actions"),
    }.get(variant, ("count", "goals", "traj", "actions"))


@pytest.mark.parametrize("augment", [None, AugmentConfig(shift=2, brightness=0.2, contrast=0.2)])
def test_resume_continues_from_the_latest_checkpoint(
    tmp_path: Path, samples: list[Sample], augment: AugmentConfig | None
) -> None:
    straight = train(samples, tiny_train_config(steps=4, augment=augment), tmp_path / "a", **QUIET)
    # A run that crashed after step 2: only its step-2 checkpoint is there.
    (tmp_path / "b" / "checkpoints").mkdir(parents=True)
    for name in ("step-000002.safetensors", "step-000002.optim.safetensors"):
        shutil.copy(tmp_path / "a" / "checkpoints" / name, tmp_path / "b" / "checkpoints" / name)
    assert latest_checkpoint(tmp_path / "b").name == "step-000002.safetensors"
    lines: list[str] = []
    resumed = train(samples, tiny_train_config(steps=4, augment=augment), tmp_path / "b", log=lines.append)
    assert any("resuming from" in line and "(step 2)" in line for line in lines)
    assert resumed.losses == pytest.approx(straight.losses[2:], rel=1e-4)
    a, b = load_checkpoint(straight.model_path).net, load_checkpoint(resumed.model_path).net
    for (name, p), q in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.allclose(p, q, atol=1e-5), name


def test_save_and_load_give_identical_outputs(tmp_path: Path, trained: Path, samples: list[Sample]) -> None:
    ckpt = load_checkpoint(trained)
    copy = save_checkpoint(
        tmp_path / "copy.safetensors", ckpt.net, ckpt.tokenizer, ckpt.stats, info=ckpt.info
    )
    again = load_checkpoint(copy)
    image = torch.from_numpy(samples[0].image)[None]
    instr = torch.tensor([ckpt.tokenizer.text_ids(samples[0].instruction)])
    with torch.no_grad():
        ids = torch.tensor([[1, 7]])
        a = ckpt.net(image, None, instr, ids, torch.zeros_like(ids))
        b = again.net(image, None, instr, ids, torch.zeros_like(ids))
    assert torch.equal(a, b)
    grammar = Grammar(ckpt.tokenizer, ckpt.config.answer)
    assert greedy_decode(ckpt.net, grammar, image, instr) == greedy_decode(again.net, grammar, image, instr)


def test_a_float16_export_is_half_the_size_and_loads_as_float32(
    tmp_path: Path, trained: Path, samples: list[Sample]
) -> None:
    ckpt = load_checkpoint(trained)
    half = export_checkpoint(trained, tmp_path / "half.safetensors")
    assert half.stat().st_size < 0.6 * trained.stat().st_size
    again = load_checkpoint(half)
    assert again.info == ckpt.info and again.tokenizer.to_dict() == ckpt.tokenizer.to_dict()
    for (name, p), q in zip(ckpt.net.state_dict().items(), again.net.state_dict().values(), strict=True):
        assert q.dtype == p.dtype
        assert torch.allclose(p, q, rtol=1e-3, atol=1e-4), name
    image = torch.from_numpy(samples[0].image)[None]
    instr = torch.tensor([ckpt.tokenizer.text_ids(samples[0].instruction)])
    ids = torch.tensor([[1, 7]])
    with torch.no_grad():
        a = ckpt.net(image, None, instr, ids, torch.zeros_like(ids))
        b = again.net(image, None, instr, ids, torch.zeros_like(ids))
    assert torch.allclose(a, b, atol=0.05)
    assert not list(tmp_path.glob("*.optim.safetensors"))


def test_kv_cache_decoding_matches_a_full_forward(trained: Path, samples: list[Sample]) -> None:
    ckpt = load_checkpoint(trained)
    grammar = Grammar(ckpt.tokenizer, ckpt.config.answer)
    image = torch.from_numpy(samples[3].image)[None]
    instr = torch.tensor([ckpt.tokenizer.text_ids(samples[3].instruction)])
    ids = greedy_decode(ckpt.net, grammar, image, instr)
    slots, choice = grammar.walk(ids)
    with torch.no_grad():
        logits = ckpt.net(image, None, instr, torch.tensor([ids[:-1]]), torch.tensor([slots]))[0]
    state = grammar.start()
    for t, token in enumerate(ids[1:]):
        if choice[t]:
            masked = logits[t].masked_fill(~state.mask(), float("-inf"))
            assert int(masked.argmax()) == token
        state.feed(token)


def test_truncated_checkpoint_gives_a_clear_error(tmp_path: Path, trained: Path) -> None:
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(trained.read_bytes()[:1000])
    with pytest.raises(
        CheckpointError, match=re.escape(f"cannot load checkpoint {str(bad)!r}: not a readable")
    ):
        load_checkpoint(bad)


@pytest.mark.parametrize(
    ("content", "message"),
    [(b"", "not a readable safetensors file"), (b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ", "not an spr")],
)
def test_bad_checkpoints_name_the_file(tmp_path: Path, content: bytes, message: str) -> None:
    bad = tmp_path / "x.safetensors"
    bad.write_bytes(content)
    with pytest.raises(CheckpointError, match=re.escape(str(bad))) as err:
        load_checkpoint(bad)
    assert message in str(err.value)


def test_missing_checkpoint(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="no such file"):
        load_checkpoint(tmp_path / "nope.safetensors")


def test_resume_refuses_another_model_config(tmp_path: Path, samples: list[Sample]) -> None:
    train(samples, tiny_train_config(steps=2), tmp_path, **QUIET)
    with pytest.raises(ModelError, match="was trained with another model config"):
        train(samples, tiny_train_config(steps=4, variant="baseline"), tmp_path, **QUIET)


def test_fine_tuning_starts_from_the_given_checkpoint(tmp_path: Path, samples: list[Sample]) -> None:
    base = train(samples, tiny_train_config(steps=20, lr=1e-2), tmp_path / "base", **QUIET)
    export = export_checkpoint(base.model_path, tmp_path / "base16.safetensors")  # float16, as shipped
    scratch = train(samples, tiny_train_config(steps=2), tmp_path / "scratch", **QUIET)
    lines: list[str] = []
    tuned = train(samples, tiny_train_config(steps=2), tmp_path / "tuned", init=export, log=lines.append)
    assert any("fine-tuning from" in line for line in lines)
    # the first loss is the trained network's, far below a fresh network's
    assert tuned.losses[0] < 0.8 * scratch.losses[0]
    info = load_checkpoint(tuned.model_path).info
    assert info["init"]["file"] == "base16.safetensors" and len(info["init"]["sha256"]) == 64
    tokenizer = load_checkpoint(tuned.model_path).tokenizer
    assert tokenizer.to_json() == load_checkpoint(export).tokenizer.to_json()


def test_fine_tuning_refuses_another_model_config_and_names_a_missing_file(
    tmp_path: Path, samples: list[Sample], trained: Path
) -> None:
    with pytest.raises(ModelError, match="was trained with another model config"):
        train(samples, tiny_train_config(variant="baseline"), tmp_path / "a", init=trained, **QUIET)
    with pytest.raises(CheckpointError, match=r"nope\.safetensors"):
        train(samples, tiny_train_config(), tmp_path / "b", init=tmp_path / "nope.safetensors", **QUIET)
    assert not (tmp_path / "a" / "model.safetensors").exists()


def test_a_wrist_camera_model_trains_and_needs_the_wrist_image(tmp_path: Path, samples: list[Sample]) -> None:
    from dataclasses import replace
    from types import SimpleNamespace

    from spr_reference.model.policy import SPRPolicy

    from ._helpers import TINY

    with_wrist = [replace(s, wrist_image=s.image[::-1].copy()) for s in samples[:16]]
    config = tiny_train_config(steps=2, model=TINY.model_copy(update={"wrist": True}))
    policy = SPRPolicy.from_checkpoint(train(with_wrist, config, tmp_path, **QUIET).model_path)
    out = policy(SimpleNamespace(image=samples[0].image, wrist_image=samples[0].image), "lift")
    assert out.actions.shape == (TINY.answer.chunk, 7)
    with pytest.raises(ValueError, match="has no wrist image"):
        policy(SimpleNamespace(image=samples[0].image, wrist_image=None), "lift")
