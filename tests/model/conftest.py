"""Shared fixtures of the model tests: tiny configs, synthetic and curated samples, a tiny checkpoint."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

if importlib.util.find_spec("torch") is None or importlib.util.find_spec("safetensors") is None:
    # Without the model's dependencies (pip install torch==2.13.0 safetensors) these tests are skipped.
    collect_ignore_glob = ["test_*.py"]
else:
    import torch

    torch.set_num_threads(1)  # tiny models: one thread is faster, and the cores are shared

from spr_reference.model.data import Sample, synthetic_samples


@pytest.fixture(scope="session")
def samples() -> list[Sample]:
    return synthetic_samples(48, image_size=32, chunk=2, rng=np.random.default_rng(0))


def _episode(seed: int):  # a two-goal pick-and-place demo with 32 px frames
    from spr_reference.curation import DemoEpisode, GoalSpec, TaskStructure

    rng = np.random.default_rng(seed)
    grip = ([-1.0] * 10 + [1.0] * 10) * 2 + [-1.0] * 5
    n = len(grip)
    waypoints = rng.uniform(20, 230, size=(6, 2))
    t = np.arange(n)
    knots = np.linspace(0, n - 1, len(waypoints))
    track = np.c_[np.interp(t, knots, waypoints[:, 0]), np.interp(t, knots, waypoints[:, 1])]
    return DemoEpisode(
        demo_id=f"demo_{seed}",
        instruction="put the bowls on the plates",
        actions=np.c_[rng.uniform(-1, 1, size=(n, 6)), grip],
        grip_pixels=track,
        frames=rng.integers(0, 255, size=(n, 32, 32, 3), dtype=np.uint8),
        task=TaskStructure((GoalSpec("on", "black bowl", "plate"), GoalSpec("in", "red mug", "basket"))),
    )


@pytest.fixture(scope="session")
def records_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A curated records folder written by the curation pipeline from two synthetic demos."""
    from spr_reference.curation import CurationPipeline, write_records

    out = tmp_path_factory.mktemp("records")
    write_records([_episode(0), _episode(1)], out, CurationPipeline(), settings={}, progress=False)
    return out


@pytest.fixture(scope="session")
def trained(tmp_path_factory: pytest.TempPathFactory, samples: list[Sample]) -> Path:
    """A tiny trained checkpoint."""
    from spr_reference.model.train import train

    from ._helpers import tiny_train_config

    out = tmp_path_factory.mktemp("run")
    return train(samples, tiny_train_config(), out, log=lambda _: None).model_path
