"""Fresh initial states for training demos: drawn by the task's own sampler, seeded, repeatable,
never one of the benchmark's fixed evaluation states."""

from __future__ import annotations

import numpy as np
import pytest

from spr_reference.sim.env import SimEnv

pytestmark = pytest.mark.sim


@pytest.mark.parametrize("fixture", ["lift_env", "libero_env"])
def test_a_fresh_state_is_seeded_and_not_a_fixed_one(fixture: str, request: pytest.FixtureRequest) -> None:
    env: SimEnv = request.getfixturevalue(fixture)
    np.random.seed(7)
    expected_global = np.random.random()
    np.random.seed(7)
    a = env.sample_init_state(3)
    assert np.random.random() == expected_global  # the caller's global RNG is left alone
    np.testing.assert_array_equal(a, env.sample_init_state(3))
    assert np.abs(a - env.sample_init_state(4)).max() > 1e-3
    nearest = np.abs(env.init_states - a).max(axis=1).min()
    assert nearest > 1e-3
    obs = env.reset(a)
    assert obs.step == 0


def test_a_negative_seed_is_refused(lift_env: SimEnv) -> None:
    with pytest.raises(ValueError, match="seed must be >= 0, actual value: -1"):
        lift_env.sample_init_state(-1)


def test_an_object_on_a_fixture_stands_on_it_in_a_fresh_state() -> None:
    """``libero_spatial/7``: the bowl on the stove and the bowl on the cabinet stay there (a soft
    reset once left them beside the scene, where LIBERO's site samplers count a fixture's position
    twice; ``spr_reference.sim.fixture_frames``)."""
    from spr_reference.sim import make_env
    from spr_reference.sim.fixture_frames import objects_on_fixtures

    env = make_env("libero_spatial/7")
    try:
        carried = objects_on_fixtures(env.raw_env)
        assert carried == {"akita_black_bowl_1": "flat_stove_1", "akita_black_bowl_2": "wooden_cabinet_1"}
        model, data = env.sim.model, env.sim.data

        def offsets() -> dict[str, np.ndarray]:
            out = {}
            for obj, fixture in carried.items():
                body = model.body_name2id(env.raw_env.objects_dict[obj].root_body)
                base = model.body_name2id(env.raw_env.fixtures_dict[fixture].root_body)
                out[obj] = data.body_xpos[body] - data.body_xpos[base]
            return out

        fixed = []
        for k in range(5):  # LIBERO's own states, made on a hard reset: the reference placement
            env.reset(k, render=False)
            fixed.append(offsets())
        for seed in range(3):
            env.reset(env.sample_init_state(seed), render=False)
            for obj, offset in offsets().items():
                nearest = min(np.linalg.norm(offset[:2] - f[obj][:2]) for f in fixed)
                assert nearest < 0.06, (seed, obj, offset)
                assert abs(offset[2] - fixed[0][obj][2]) < 0.01, (seed, obj, offset)
    finally:
        env.close()
