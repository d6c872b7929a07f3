"""Perturbed demos: ``spr collect --suite`` runs every episode under an ``spr eval`` suite, seeded
by its number, records the suite, and refuses what it cannot record before any episode runs."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from spr_reference.cli import main
from spr_reference.demos.recording import Demo, read_demos
from spr_reference.sim import get_task

pytestmark = pytest.mark.sim

FLAGS = ["collect", "--task", "lift", "--image-size", "0", "--max-steps", "40", "--keep-failed", "--quiet"]


def _demos(out: Path, *flags: str) -> list[Demo]:
    assert main([*FLAGS, "--episodes", "2", "--start-state", "5", "--out", str(out), *flags]) == 0
    found = read_demos(out)
    return sorted((*found.demos, *found.failed), key=lambda d: d.init_seed or 0)


@pytest.fixture(scope="module")
def plain(tmp_path_factory: pytest.TempPathFactory) -> list[Demo]:
    return _demos(tmp_path_factory.mktemp("plain") / "plain.hdf5")


def test_robot_init_offsets_each_episodes_start_by_its_own_draw(tmp_path: Path, plain: list[Demo]) -> None:
    out = tmp_path / "robot_init.hdf5"
    perturbed = _demos(out, "--suite", "robot-init")
    with h5py.File(out, "r") as f:
        assert json.loads(f["data"].attrs["env_args"])["suite"] == "robot-init"
    offsets = [p.obs["joint_pos"][0] - q.obs["joint_pos"][0] for p, q in zip(perturbed, plain, strict=True)]
    for offset in offsets:  # RobotInitJoints(norm=0.1): a 0.1 rad offset of the 7 arm joints
        assert np.linalg.norm(offset) == pytest.approx(0.1, abs=0.02)
    assert np.linalg.norm(offsets[0] - offsets[1]) > 0.01  # each episode's own direction
    # the same seeds draw the same offsets again
    again = _demos(tmp_path / "again.hdf5", "--suite", "robot-init")
    for a, p in zip(again, perturbed, strict=True):
        np.testing.assert_array_equal(a.states, p.states)


def test_language_records_each_demos_paraphrase(tmp_path: Path, plain: list[Demo]) -> None:
    perturbed = _demos(tmp_path / "language.hdf5", "--suite", "language")
    base = get_task("lift").instruction
    assert all(d.instruction == base for d in plain)
    assert all(d.instruction != base and d.instruction.strip() for d in perturbed)


def test_plain_files_carry_no_suite(tmp_path: Path) -> None:
    out = tmp_path / "plain.hdf5"
    assert main([*FLAGS, "--episodes", "1", "--out", str(out)]) == 0
    with h5py.File(out, "r") as f:
        assert "suite" not in json.loads(f["data"].attrs["env_args"])


@pytest.mark.parametrize("suite", ["drop", "faults", "nominal", "libero-pro:lan", "robotinit"])
def test_suites_it_cannot_record_are_refused_before_any_episode(
    suite: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    out = tmp_path / "demos.hdf5"
    assert main([*FLAGS, "--episodes", "1", "--out", str(out), "--suite", suite]) == 2
    assert not out.exists()
    assert "--suite must be one of camera, robot-init" in caplog.text and repr(suite) in caplog.text
