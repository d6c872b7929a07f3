"""HDF5 recording: `spr collect` round trip, replay of recorded states, the reader's errors."""

from __future__ import annotations

import re
from pathlib import Path

import h5py
import numpy as np
import pytest

from spr_reference.cli import main
from spr_reference.demos.recording import DemoFileError, DemoWriter, read_demos
from spr_reference.sim.env import SimEnv

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demos") / "lift.hdf5"
    code = main(
        [
            "collect",
            "--task",
            "lift",
            "--episodes",
            "2",
            "--out",
            str(out),
            "--image-size",
            "32",
            "--keep-failed",
            "--max-steps",
            "120",
            "--quiet",
        ]
    )
    assert code == 0
    return out


def test_collect_writes_a_valid_file(demo_file: Path) -> None:
    demos = read_demos(demo_file)
    assert len(demos) == 2 and demos.task == "lift" and demos.instruction == "pick up the red cube"
    assert demos.env_args["task"]["name"] == "lift"
    assert not list(demo_file.parent.glob(".*tmp*"))  # the temporary file is gone
    for demo in demos.demos:
        n = demo.num_samples
        assert demo.success and demo.dones[-1] == 1 and demo.dones[:-1].sum() == 0
        assert demo.actions.shape == (n, 7) and demo.states.shape[0] == n
        assert demo.obs["agentview_image"].shape == (n, 32, 32, 3)
        assert demo.obs["grip_pixel"].dtype == np.int16
        assert ((demo.obs["grip_pixel"] >= 0) & (demo.obs["grip_pixel"] <= 255)).all()
    # fresh states by default: never a fixed evaluation state, the seed recorded
    assert [(d.init_state, d.init_seed) for d in demos.demos] == [(-1, 0), (-1, 1)]


def test_collect_from_the_fixed_states_records_their_indices(tmp_path: Path) -> None:
    out = tmp_path / "fixed.hdf5"
    args = ["collect", "--task", "lift", "--episodes", "1", "--out", str(out), "--quiet", "--image-size", "0"]
    assert main([*args, "--init-states", "fixed", "--start-state", "3", "--max-steps", "120"]) == 0
    (demo,) = read_demos(out).demos
    assert (demo.init_state, demo.init_seed) == (3, None)


def test_collect_records_the_frames_multisamples(demo_file: Path, tmp_path: Path) -> None:
    """``--render-samples 0`` renders without anti-aliasing and says so in the file's settings."""
    out = tmp_path / "samples0.hdf5"
    args = ["collect", "--task", "lift", "--episodes", "1", "--out", str(out), "--image-size", "32"]
    assert main([*args, "--max-steps", "120", "--keep-failed", "--render-samples", "0", "--quiet"]) == 0
    demos, default = read_demos(out), read_demos(demo_file)
    assert demos.env_args["config"]["render_samples"] == 0
    assert default.env_args["config"]["render_samples"] is None
    # the same fresh state (seed 0), other pixels: the edges are no longer blended
    first, before = demos.demos[0], default.demos[0]
    np.testing.assert_array_equal(first.states[0], before.states[0])
    assert not np.array_equal(first.obs["agentview_image"][0], before.obs["agentview_image"][0])


def test_collect_refuses_bad_multisamples(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    out = tmp_path / "x.hdf5"
    assert (
        main(["collect", "--task", "lift", "--episodes", "1", "--out", str(out), "--render-samples", "99"])
        == 2
    )
    assert (
        "--render-samples: render_samples must be None or an integer in [0, 16], actual value: 99"
        in caplog.text
    )
    assert not out.exists()


def test_recorded_states_replay(demo_file: Path, lift_env: SimEnv) -> None:
    demo = read_demos(demo_file).demos[0]
    for k in (0, demo.num_samples // 2, demo.num_samples - 1):
        lift_env.set_state(demo.states[k])
        assert np.allclose(lift_env.grip_pos, demo.obs["eef_pos"][k], atol=1e-9)


def test_reader_rejects_a_truncated_file(demo_file: Path, tmp_path: Path) -> None:
    broken = tmp_path / "truncated.hdf5"
    broken.write_bytes(demo_file.read_bytes()[: demo_file.stat().st_size // 2])
    with pytest.raises(DemoFileError, match=r"not a readable HDF5 file|unreadable member"):
        read_demos(broken)


def test_reader_rejects_other_files(tmp_path: Path) -> None:
    other = tmp_path / "other.hdf5"
    with h5py.File(other, "w") as f:
        f.create_group("something")
    with pytest.raises(DemoFileError, match=re.escape("/: missing group '/data' (not an spr-demos file)")):
        read_demos(other)
    text = tmp_path / "notes.hdf5"
    text.write_text("hello")
    with pytest.raises(DemoFileError, match="not a readable HDF5 file"):
        read_demos(text)
    with pytest.raises(DemoFileError, match="no such file"):
        read_demos(tmp_path / "missing.hdf5")


def test_reader_names_inconsistent_datasets(demo_file: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.hdf5"
    bad.write_bytes(demo_file.read_bytes())
    with h5py.File(bad, "a") as f:
        del f["data/demo_1/actions"]
        f["data/demo_1"].create_dataset("actions", data=np.zeros((3, 6)))
    with pytest.raises(DemoFileError, match=re.escape("/data/demo_1/actions: must have shape (N, 7)")):
        read_demos(bad)
    with h5py.File(bad, "a") as f:
        del f["data/demo_1"]
    with pytest.raises(DemoFileError, match="attribute total is 2 but the file holds 1 demos"):
        read_demos(bad)


def test_writer_leaves_nothing_behind_on_error(tmp_path: Path) -> None:
    target = tmp_path / "never.hdf5"
    with (
        pytest.raises(RuntimeError, match="boom"),
        DemoWriter(target, task="lift", instruction="x", env_args={}),
    ):
        raise RuntimeError("boom")
    assert not target.exists() and not list(tmp_path.iterdir())


def test_collect_reports_unknown_tasks(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    assert main(["collect", "--task", "lfit", "--episodes", "1", "--out", str(tmp_path / "x.hdf5")]) == 2
    assert "unknown task 'lfit'" in caplog.text
    assert not list(tmp_path.iterdir())
