"""Fixtures of the simulation tests: one env per task family, built once per module."""

from __future__ import annotations

import importlib.util
from collections.abc import Iterator

import pytest

if importlib.util.find_spec("robosuite") is None or importlib.util.find_spec("libero") is None:
    pytest.skip("the simulation extra is not installed (pip install -e '.[sim]')", allow_module_level=True)

from spr_reference.sim.env import EnvConfig, SimEnv, make_env


@pytest.fixture(scope="module")
def lift_env() -> Iterator[SimEnv]:
    env = make_env("lift", EnvConfig(image_size=96))
    yield env
    env.close()


@pytest.fixture(scope="module")
def libero_env() -> Iterator[SimEnv]:
    env = make_env("libero_spatial/0", EnvConfig(image_size=96))
    yield env
    env.close()
