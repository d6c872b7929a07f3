"""The policy: text, plan and continuous actions, in the shape the harness runner reads; the CLI."""

from __future__ import annotations

import argparse
import json
import logging
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from progress_monitor import ActionDecoder, ProgressMonitor, parse_plan
from progress_monitor.testing import plans
from spr_reference.model.cli import add_train_parser, run_train
from spr_reference.model.data import Sample
from spr_reference.model.errors import CheckpointError
from spr_reference.model.policy import SPRPolicy, read_answer
from spr_reference.model.records import load_samples
from spr_reference.model.tokenizer import SPRTokenizer, token_to_bin

from ._helpers import TINY


def test_policy_returns_text_plan_and_unnormalised_actions(trained: Path, samples: list[Sample]) -> None:
    policy = SPRPolicy.from_checkpoint(trained, threads=1)
    obs = SimpleNamespace(image=samples[0].image, wrist_image=None)
    out = policy(obs, samples[0].instruction)
    assert out.actions.shape == (TINY.answer.chunk, 7)
    assert out.answer is out.plan
    stats = policy.checkpoint.stats
    decoder = ActionDecoder(token_to_bin=token_to_bin, q01=stats.q01, q99=stats.q99, mask=stats.mask)
    assert parse_plan(out.text, action_decoder=decoder) == out.plan
    low, high = np.array(stats.q01), np.array(stats.q99)
    assert np.all(out.actions[:, :6] >= low[:6] - 1e-9) and np.all(out.actions[:, :6] <= high[:6] + 1e-9)
    assert np.all(np.abs(out.actions[:, 6]) < 1.0)  # the gripper stays normalised
    monitor = ProgressMonitor()
    monitor.reset(samples[0].instruction)
    assert monitor.step(out.answer) is not None
    # Same input, same answer; a bare image works too.
    assert policy(samples[0].image, samples[0].instruction).ids == out.ids
    # The count's probability rides on the plan (the text cannot hold it).
    assert 0 < out.plan.count_confidence <= 1
    assert monitor.step(out.answer).subtask_count == out.plan.count


def test_policy_fits_the_harness_runner_split(trained: Path, samples: list[Sample]) -> None:
    runner = pytest.importorskip("spr_reference.loop.runner")
    out = SPRPolicy.from_checkpoint(trained, threads=1)(samples[1].image, "return to initial position")
    answer, chunk, text = runner._split(out)
    assert chunk.shape == (TINY.answer.chunk, 7) and answer is out.plan
    assert text == out.text  # the runner logs the model's own text


def test_observation_without_image_is_refused(trained: Path) -> None:
    with pytest.raises(ValueError, match="the observation has no image"):
        SPRPolicy.from_checkpoint(trained, threads=1)(SimpleNamespace(image=None), "lift")


def test_from_checkpoint_names_the_bad_file(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match=r"nope\.safetensors"):
        SPRPolicy.from_checkpoint(tmp_path / "nope.safetensors")


def test_spr_train_command(tmp_path: Path, records_dir: Path) -> None:
    parser = argparse.ArgumentParser()
    add_train_parser(parser.add_subparsers(dest="command"))
    config = tmp_path / "cfg.json"
    config.write_text(json.dumps({"model": TINY.model_dump(mode="json"), "steps": 2, "batch_size": 8,
                                  "threads": 1, "val_every": 1, "checkpoint_every": 1}))  # fmt: skip
    args = parser.parse_args(["train", "--data", str(records_dir), "--config", str(config),
                              "--out", str(tmp_path / "run"), "--quiet"])  # fmt: skip
    assert args.handler(args) == 0
    assert (tmp_path / "run" / "model.safetensors").is_file()
    assert len((tmp_path / "run" / "metrics.jsonl").read_text().splitlines()) == 2
    bad = parser.parse_args(["train", "--data", str(tmp_path / "missing"), "--out", str(tmp_path / "x")])
    assert run_train(bad) == 1


def test_spr_train_reads_several_record_folders_together(
    tmp_path: Path, records_dir: Path, caplog: pytest.LogCaptureFixture
) -> None:
    parser = argparse.ArgumentParser()
    add_train_parser(parser.add_subparsers(dest="command"))
    config = tmp_path / "cfg.json"
    config.write_text(json.dumps({"model": TINY.model_dump(mode="json"), "steps": 1, "batch_size": 4,
                                  "threads": 1, "val_fraction": 0.0}))  # fmt: skip
    one = len(load_samples(records_dir))
    args = parser.parse_args(["train", "--data", str(records_dir), str(records_dir), "--config", str(config),
                              "--out", str(tmp_path / "run"), "--quiet"])  # fmt: skip
    with caplog.at_level(logging.INFO, logger="spr.train"):
        assert args.handler(args) == 0
    assert caplog.text.count(f"{one} samples from {records_dir}") == 2
    assert f"{2 * one} train / 0 val samples" in caplog.text


def test_the_shipped_lift_checkpoint_loads_and_answers() -> None:
    from spr_reference.model.policy import pretrained_path

    if not pretrained_path("lift").is_file():
        pytest.skip("no shipped checkpoint in this checkout")
    policy = SPRPolicy.pretrained("lift", threads=1)
    image = np.full((128, 128, 3), 120, dtype=np.uint8)
    out = policy(image, "pick up the red cube")
    assert out.plan.count is not None and out.actions.shape == (8, 7)
    assert 0 < out.plan.count_confidence <= 1
    with pytest.raises(KeyError, match=re.escape("no shipped checkpoint for task 'push', variant 'full'")):
        SPRPolicy.pretrained("push")
    with pytest.raises(KeyError, match=re.escape("shipped: ['lift:full', 'lift:baseline'")):
        SPRPolicy.pretrained("stack", "no_rewind")


def test_every_listed_shipped_checkpoint_exists_with_its_variant() -> None:
    from spr_reference.model.checkpoint import load_checkpoint
    from spr_reference.model.policy import PRETRAINED, pretrained_path

    if not pretrained_path("lift").is_file():
        pytest.skip("no shipped checkpoint in this checkout")
    for task, variants in PRETRAINED.items():
        for variant in variants:
            ckpt = load_checkpoint(pretrained_path(task, variant))
            assert ckpt.info["variant"] == variant, (task, variant)
            assert pretrained_path(task, variant).stat().st_size < 8_000_000
    assert pretrained_path("libero_object/3") == pretrained_path("libero_object")  # one model, 10 tasks
    folder = pretrained_path("lift").parent
    listed = {pretrained_path(t, v).name for t, vs in PRETRAINED.items() for v in vs}
    assert {p.name for p in folder.glob("*.safetensors")} == listed


def test_the_policy_reads_its_ids_once_and_its_text_is_their_rendering(
    trained: Path, samples: list[Sample]
) -> None:
    policy = SPRPolicy.from_checkpoint(trained, threads=1)
    for sample in samples[:4]:
        out = policy(sample.image, sample.instruction)
        assert out.text == policy.tokenizer.decode(out.ids)  # the model's own decoded text
        again = parse_plan(out.text, strict=True, action_decoder=policy.decoder)
        assert out.plan == again and out.plan.actions == again.actions  # the same floats, bit for bit
        assert np.array_equal(out.actions, np.asarray(again.actions, dtype=np.float64))


_DECODER = ActionDecoder(
    token_to_bin=token_to_bin, q01=(-0.5,) * 7, q99=(0.5,) * 7, mask=(True,) * 6 + (False,)
)


@settings(max_examples=150)
@given(
    plans(),
    st.none() | st.lists(st.lists(st.integers(0, 254), min_size=7, max_size=7), min_size=1, max_size=8),
    st.none() | st.floats(0.0, 1.0),
)
def test_read_answer_equals_parsing_the_rendered_text(plan, bins, confidence) -> None:
    tokenizer = SPRTokenizer()
    ids = tokenizer.encode_plan(plan, bins)
    text, read = read_answer(tokenizer, _DECODER, ids, confidence)
    assert text == tokenizer.decode(ids)
    assume(text)  # an answer of no field renders as "", which a strict parse refuses
    parsed = parse_plan(text, strict=True, action_decoder=_DECODER)
    assert read == parsed and read.actions == parsed.actions
    assert read.count_confidence == confidence
    assert read.actions == (None if bins is None else tuple(_DECODER.decode_bins(row) for row in bins))
