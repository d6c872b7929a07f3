"""The world a task builds does not depend on the caller's global RNG (robosuite samples cube sizes
from it at model construction), so every process sees the same initial states."""

from __future__ import annotations

import numpy as np
import pytest

from spr_reference.sim.env import EnvConfig, make_env

pytestmark = pytest.mark.sim


def build_states(seed: int) -> tuple[np.ndarray, np.ndarray]:
    np.random.seed(seed)
    env = make_env("lift", EnvConfig(image_size=64))
    try:
        return env.init_states.copy(), np.array(env.raw_env.cube.size)
    finally:
        env.close()


def test_initial_states_do_not_depend_on_the_global_rng():
    states_a, size_a = build_states(1)
    states_b, size_b = build_states(12345)
    np.testing.assert_array_equal(size_a, size_b)
    np.testing.assert_array_equal(states_a, states_b)


def test_building_an_env_leaves_the_callers_global_rng_alone():
    np.random.seed(3)
    expected = np.random.random()
    np.random.seed(3)
    make_env("lift", EnvConfig(image_size=64)).close()
    assert np.random.random() == expected
