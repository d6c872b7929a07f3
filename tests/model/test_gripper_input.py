"""``ModelConfig.gripper_width``: the finger distance as one prefix token (proprioception)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import parse_plan
from spr_reference.model.checkpoint import export_checkpoint
from spr_reference.model.decoding import decode_answer
from spr_reference.model.decoding_reference import reference_decode_answer
from spr_reference.model.errors import ModelError
from spr_reference.model.grammar import Grammar
from spr_reference.model.network import SPRNet
from spr_reference.model.policy import SPRPolicy, gripper_width
from spr_reference.model.records import load_samples
from spr_reference.model.tokenizer import SPRTokenizer
from spr_reference.model.train import train

from ._helpers import TINY, tiny_train_config
from .conftest import _episode

GRIPPER = TINY.model_copy(update={"gripper_width": True})


def _image(seed: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (1, 32, 32, 3), generator=gen, dtype=torch.uint8)


@pytest.fixture(scope="module")
def gripper_records(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Records of two demos whose finger distance closes from 8 cm to 4 cm and opens again."""
    from spr_reference.curation import CurationPipeline, write_records

    episodes = []
    for seed in (0, 1):
        episode = _episode(seed)
        closed = episode.actions[:, 6] > 0
        episodes.append(replace(episode, gripper_width=np.where(closed, 0.04, 0.08) + 0.001 * seed))
    out = tmp_path_factory.mktemp("gripper-records")
    write_records(episodes, out, CurationPipeline(), settings={}, progress=False)
    return out


def test_records_carry_the_finger_distance_of_their_frame(gripper_records: Path) -> None:
    samples = load_samples(gripper_records)
    closed = {f"demo_{seed}": _episode(seed).actions[:, 6] > 0 for seed in (0, 1)}
    for s in samples:
        seed = int(s.meta["demo"].split("_")[1])
        expected = (0.04 if closed[s.meta["demo"]][s.meta["frame"]] else 0.08) + 0.001 * seed
        assert s.gripper_width == pytest.approx(expected)


def test_records_of_demos_without_finger_positions_carry_none(records_dir: Path) -> None:
    assert {s.gripper_width for s in load_samples(records_dir)} == {None}


def test_without_the_flag_the_network_draws_the_same_parameters() -> None:
    torch.manual_seed(3)
    plain = SPRNet(TINY, 60).state_dict()
    torch.manual_seed(3)
    with_gripper = SPRNet(GRIPPER, 60).state_dict()
    extra = sorted(set(with_gripper) - set(plain))
    assert extra and all(name.startswith("gripper.") for name in extra)
    for name, value in plain.items():
        assert torch.equal(value, with_gripper[name]), name


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), width=st.floats(0.0, 0.08), other=st.floats(0.0, 0.08))
def test_the_width_moves_only_its_own_token(seed: int, width: float, other: float) -> None:
    torch.manual_seed(seed)
    net = SPRNet(GRIPPER, 60).eval()
    image = _image(seed)
    instr = torch.ones(1, 3, dtype=torch.long)
    n_img = GRIPPER.grid**2
    with torch.no_grad():
        a = net.prefix(image, None, instr, torch.tensor([width]))
        b = net.prefix(image, None, instr, torch.tensor([other]))
    assert a.shape[1] == n_img + 1 + 3
    keep = [i for i in range(a.shape[1]) if i != n_img]
    torch.testing.assert_close(a[:, keep], b[:, keep])
    if width != other:
        assert not torch.allclose(a[:, n_img], b[:, n_img])


def test_a_gripper_model_refuses_to_run_without_the_width() -> None:
    net = SPRNet(GRIPPER, 60).eval()
    with pytest.raises(ValueError, match="needs the gripper opening"):
        net.prefix(torch.zeros(1, 32, 32, 3, dtype=torch.uint8), None, torch.ones(1, 2, dtype=torch.long))


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), width=st.floats(0.0, 0.1))
def test_fast_decoding_equals_the_reference_with_the_gripper_token(seed: int, width: float) -> None:
    tok = SPRTokenizer.build(["pick up the cube"])
    grammar = Grammar(tok, GRIPPER.answer)
    torch.manual_seed(seed)
    net = SPRNet(GRIPPER, tok.vocab_size).eval()
    image = _image(seed)
    instr = torch.tensor([tok.text_ids("pick up the cube")])
    gripper = torch.tensor([width])
    fast = decode_answer(net, grammar, image, instr, gripper=gripper)
    assert fast == reference_decode_answer(net, grammar, image, instr, gripper=gripper)


def test_training_refuses_samples_without_the_width(records_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="gripper_width: true but the sample's gripper opening is None"):
        train(load_samples(records_dir), tiny_train_config(model=GRIPPER), tmp_path, log=lambda _: None)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), "0.04", True, [0.04]])
def test_training_refuses_a_malformed_width_naming_it(
    gripper_records: Path, tmp_path: Path, bad: object
) -> None:
    samples = load_samples(gripper_records)
    samples[3] = replace(samples[3], gripper_width=bad)  # type: ignore[arg-type]
    with pytest.raises(ModelError, match=r"sample 3 .* gripper opening is"):
        train(samples, tiny_train_config(model=GRIPPER), tmp_path, log=lambda _: None)


def test_a_gripper_model_trains_exports_and_answers_from_the_finger_joints(
    gripper_records: Path, tmp_path: Path
) -> None:
    samples = load_samples(gripper_records)
    result = train(samples, tiny_train_config(model=GRIPPER, steps=3), tmp_path, log=lambda _: None)
    half = export_checkpoint(result.model_path, tmp_path / "half.safetensors")
    for path in (result.model_path, half):
        policy = SPRPolicy.from_checkpoint(path)
        assert policy.checkpoint.config.gripper_width
        observation = SimpleNamespace(image=samples[0].image, gripper_qpos=np.array([0.02, -0.02]))
        out = policy(observation, "put the bowls on the plates")
        assert parse_plan(out.text, action_decoder=policy.decoder) == out.plan
        with pytest.raises(ValueError, match="needs gripper_qpos"):
            policy(SimpleNamespace(image=samples[0].image), "put the bowls on the plates")


@pytest.mark.parametrize(
    ("qpos", "ok"),
    [((0.03, -0.03), True), ((0.0, 0.0), True), (None, False), ((0.1,), False), ((np.nan, 0.0), False)],
)
def test_the_width_is_read_from_the_two_finger_joints(qpos: tuple[float, ...] | None, ok: bool) -> None:
    observation = SimpleNamespace(gripper_qpos=None if qpos is None else np.array(qpos))
    if ok:
        assert gripper_width(observation) == pytest.approx(qpos[0] - qpos[1])  # type: ignore[index]
    else:
        with pytest.raises(ValueError, match="gripper_qpos, two finite finger positions"):
            gripper_width(observation)
