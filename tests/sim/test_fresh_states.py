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
