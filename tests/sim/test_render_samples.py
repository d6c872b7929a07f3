"""``EnvConfig.render_samples``: validated; ``None`` leaves the frames alone, ``0`` changes them."""

from __future__ import annotations

import re

import numpy as np
import pytest
from pydantic import ValidationError

from spr_reference.sim.camera import to_policy_image
from spr_reference.sim.env import EnvConfig, SimEnv, make_env
from spr_reference.sim.observation import check_render_samples


@pytest.mark.parametrize("value", [None, 0, 1, 4, 16])
def test_valid_render_samples_are_kept(value: int | None) -> None:
    config = EnvConfig(render_samples=value)
    assert config.render_samples == value
    assert EnvConfig.model_validate_json(config.model_dump_json()) == config


def test_render_samples_default_to_the_models_own() -> None:
    assert EnvConfig().render_samples is None
    assert EnvConfig.model_validate({"image_size": 64}) == EnvConfig(image_size=64)  # older settings


@pytest.mark.parametrize(
    ("value", "shown"),
    [(-1, "-1"), (17, "17"), (True, "True"), (4.0, "4.0"), ("4", "'4'")],
)
def test_bad_render_samples_are_named(value: object, shown: str) -> None:
    message = f"render_samples must be None or an integer in [0, 16], actual value: {shown}"
    with pytest.raises(ValidationError, match=re.escape(message)):
        EnvConfig(render_samples=value)
    with pytest.raises(ValueError, match=re.escape(message)):
        check_render_samples(value)


@pytest.mark.sim
def test_none_keeps_todays_frames_and_zero_changes_them_also_after_a_rebuild() -> None:
    from spr_reference.conditions.perturbations import Distractor, PerturbationSet

    env = make_env("libero_object/0", EnvConfig(image_size=128, render_samples=None))
    owner = env  # the harness env that closes the simulator (once)
    try:
        env.reset(0, render=False)
        sim = env.sim
        assert sim.model._model.vis.quality.offsamples == 4  # MuJoCo's default, untouched
        assert sim._render_context_offscreen.con.offSamples == 4
        default = env.render()
        sim._render_context_offscreen.gl_ctx.make_current()
        robosuite = sim.render(camera_name="agentview", width=128, height=128)
        np.testing.assert_array_equal(default, to_policy_image(robosuite))  # today's pixels, bit for bit

        # a second harness env over the same simulator (its renderer exists: buffers re-made)
        zero = owner = SimEnv(env.task, EnvConfig(image_size=128, render_samples=0), env._raw)
        assert sim._render_context_offscreen.con.offSamples == 0
        frame = zero.render()
        assert frame.shape == default.shape == (128, 128, 3) and frame.dtype == np.uint8
        assert np.mean(frame != default) > 0.01  # the edges are no longer anti-aliased

        zero.set_perturbations(PerturbationSet(items=(Distractor(),)))  # a model rebuild
        assert zero.sim is not sim
        assert zero.sim.model._model.vis.quality.offsamples == 0
        zero.reset(0, render=False)
        assert zero.sim._render_context_offscreen.con.offSamples == 0
        assert zero.render().shape == (128, 128, 3)
    finally:
        owner.close()
