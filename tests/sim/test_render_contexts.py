"""Several simulators in one process: closing or rebuilding one must not spoil another's images.

robosuite 1.4 frees a render context in whatever GL context is current, which deleted another
env's textures and buffers (its images turned to garbage: a mean pixel error over 200 measured
before the fix). The evaluation's worker cache closes and rebuilds envs all the time.
"""

from __future__ import annotations

import numpy as np
import pytest

from spr_reference.conditions import Distractor, PerturbationSet
from spr_reference.sim.env import EnvConfig, make_env

pytestmark = pytest.mark.sim


def _error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(int) - b.astype(int)).mean())


def test_closing_an_env_leaves_the_others_images_intact() -> None:
    first = make_env("lift", EnvConfig(image_size=64))
    second = make_env("lift", EnvConfig(image_size=64))
    reference = second.reset(1).image.copy()
    first.close()
    assert _error(second.reset(1).image, reference) == 0.0
    third = make_env("lift", EnvConfig(image_size=64))
    third.reset(0)
    assert _error(second.reset(1).image, reference) == 0.0
    assert _error(third.reset(1).image, reference) == 0.0
    second.close()
    third.close()


def test_rebuilding_one_env_for_a_distractor_leaves_the_others_images_intact() -> None:
    rebuilt = make_env("lift", EnvConfig(image_size=64))
    other = make_env("lift", EnvConfig(image_size=64))
    reference = other.reset(2).image.copy()
    rebuilt.set_perturbations(PerturbationSet(seed=1, items=[Distractor()]))
    rebuilt.reset(2)  # the model is rebuilt with the distractor's body
    assert _error(other.reset(2).image, reference) == 0.0
    rebuilt.close()
    other.close()
