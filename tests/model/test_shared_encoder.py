"""``ModelConfig.shared_encoder``: the wrist camera through the policy camera's CNN body."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from progress_monitor import parse_plan
from spr_reference.model.checkpoint import export_checkpoint
from spr_reference.model.checkpoint_files import checkpoint_model_config
from spr_reference.model.config import ModelConfig
from spr_reference.model.network import ConvEncoder, GridTokens, SPRNet, prepare_images
from spr_reference.model.policy import SPRPolicy
from spr_reference.model.records import load_samples
from spr_reference.model.train import train

from ._helpers import TINY, tiny_train_config
from .test_depth_wrist import depth_records  # noqa: F401  (the fixture)

SHARED = TINY.model_copy(update={"wrist": True, "shared_encoder": True, "wrist_grid": 2})
OWN = SHARED.model_copy(update={"shared_encoder": False})


def _nets(seed: int = 0) -> tuple[SPRNet, SPRNet]:
    torch.manual_seed(seed)
    return SPRNet(SHARED, 60).eval(), SPRNet(OWN, 60).eval()


def test_sharing_saves_exactly_the_wrist_cnn_body() -> None:
    shared, own = _nets()
    assert type(shared.wrist) is GridTokens and isinstance(own.wrist, ConvEncoder)
    body = sum(p.numel() for p in own.wrist.body.parameters())
    assert own.num_parameters() - shared.num_parameters() == body > 0
    assert not any(name.startswith("wrist.body") for name, _ in shared.named_parameters())


def test_the_config_refuses_sharing_without_a_wrist_camera() -> None:
    with pytest.raises(ValidationError, match="shared_encoder needs wrist: true"):
        ModelConfig.model_validate({**TINY.model_dump(), "shared_encoder": True})


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), batch=st.integers(1, 3))
def test_one_cnn_pass_gives_each_cameras_own_tokens(seed: int, batch: int) -> None:
    """The batched pass equals separate passes, and one camera's pixels never move the other's tokens."""
    shared, _ = _nets(seed)
    gen = torch.Generator().manual_seed(seed)
    image, hand, other = (
        torch.randint(0, 256, (batch, 32, 32, 3), generator=gen, dtype=torch.uint8) for _ in "abc"
    )
    instr = torch.ones(batch, 3, dtype=torch.long)
    n_img, n_wrist = SHARED.grid**2, SHARED.wrist_grid**2
    with torch.no_grad():
        prefix = shared.prefix(image, hand, instr)
        moved = shared.prefix(image, other, instr)
        alone_img = shared.image(prepare_images(image, 32)) + shared.segment[0]
        alone_wrist = shared.wrist(shared.image.body(prepare_images(hand, 32))) + shared.segment[1]
    torch.testing.assert_close(prefix[:, :n_img], alone_img, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(prefix[:, n_img : n_img + n_wrist], alone_wrist, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(moved[:, :n_img], prefix[:, :n_img], rtol=1e-5, atol=1e-5)
    if not torch.equal(hand, other):
        assert not torch.allclose(moved[:, n_img : n_img + n_wrist], prefix[:, n_img : n_img + n_wrist])


def test_a_shared_encoder_model_trains_exports_and_answers(tmp_path: Path, depth_records: Path) -> None:  # noqa: F811
    samples = load_samples(depth_records)
    model = SHARED.model_copy(update={"wrist_grid": 4})
    result = train(samples, tiny_train_config(model=model, steps=3), tmp_path, log=lambda _: None)
    assert checkpoint_model_config(result.model_path)["shared_encoder"] is True
    half = export_checkpoint(result.model_path, tmp_path / "half.safetensors")
    for path in (result.model_path, half):
        policy = SPRPolicy.from_checkpoint(path)
        out = policy(SimpleNamespace(image=samples[0].image, wrist_image=samples[0].wrist_image), "lift")
        assert parse_plan(out.text, action_decoder=policy.decoder) == out.plan
