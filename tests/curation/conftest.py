"""Shared fixtures: synthetic pick-and-place episodes, and (sim) tiny demos recorded by the harness."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

from spr_reference.curation import DemoEpisode

from .synthetic import synthetic_episode


@pytest.fixture
def episode() -> DemoEpisode:
    return synthetic_episode(0, n_goals=2)


@pytest.fixture(scope="session")
def sim_demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two lift demos recorded by the harness as the README says (``spr collect``'s defaults:
    128 px images, fresh initial states)."""
    pytest.importorskip("robosuite")
    os.environ.setdefault("MUJOCO_GL", "egl")
    from spr_reference.cli import main

    path = tmp_path_factory.mktemp("demos") / "lift.hdf5"
    status = main(["collect", "--task", "lift", "--episodes", "2", "--out", str(path), "--quiet"])
    assert status == 0
    return path


@pytest.fixture(scope="session")
def libero_datasets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """LIBERO-release, no-noops and LeRobot v2.1/v3.0 datasets of ``libero_spatial/0`` made by the
    harness: a demo cut short (its replay fails) and one that re-grasps (``libero_fixtures``)."""
    pytest.importorskip("robosuite")
    os.environ.setdefault("MUJOCO_GL", "egl")
    from .libero_fixtures import make_datasets

    return make_datasets(tmp_path_factory.mktemp("libero_datasets"))
