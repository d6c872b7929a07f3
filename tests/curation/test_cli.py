"""``spr curate`` on a small synthetic harness file (written with the harness's DemoWriter; no simulator)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest

from progress_monitor import parse_plan
from spr_reference.curation import RecordDataset

from .synthetic import synthetic_episode

pytest.importorskip("h5py")


def _write_demos(path: Path, *, images: bool = True) -> Path:
    from spr_reference.demos.recording import DemoWriter

    settings = {"task": {"family": "robosuite", "env_class": "Stack", "name": "stack"}}
    with DemoWriter(
        path, task="stack", instruction="stack the red cube on the green cube", env_args=settings
    ) as w:
        for seed in range(3):
            ep = synthetic_episode(seed, frames_per_phase=8, images=True, size=16)
            n = ep.length
            obs = {
                "eef_pos": np.zeros((n, 3)),
                "eef_quat": np.zeros((n, 4)),
                "gripper_qpos": np.zeros((n, 2)),
                "joint_pos": np.zeros((n, 7)),
                "grip_pixel": np.floor(ep.grip_pixels).astype(np.int16),
            }
            if images:
                obs["agentview_image"] = ep.frames
            w.add(
                np.zeros((n, 4)), ep.actions, obs, success=True, init_state=seed, instruction=ep.instruction
            )
    return path


@pytest.fixture
def demo_file(tmp_path: Path) -> Path:
    return _write_demos(tmp_path / "demos.hdf5")


def _run(*args: str) -> int:
    from spr_reference.cli import main

    return main(["curate", *args, "--quiet"])


@pytest.mark.parametrize("variant", ["full", "no-semantics", "baseline"])
def test_variants(demo_file: Path, tmp_path: Path, variant: str) -> None:
    out = tmp_path / variant
    assert _run(str(demo_file), str(out), "--variant", variant, "--chunk", "4") == 0
    ds = RecordDataset(out)
    assert len(ds) == 3 * (8 + 8 + 6) + 3 * 9  # forward frames + frames 8..0 rewound, per demo
    first = ds[0]
    assert first.image is not None and first.image.shape == (16, 16, 3)
    assert parse_plan(first.text) == first.plan
    assert first.meta["task"] == "stack" and first.meta["init_state"] == 0
    if variant == "full":
        assert [s.description for s in first.plan.subtasks] == [
            "pick up the red cube",
            "place it on the green cube",
        ]
    elif variant == "no-semantics":
        assert first.text.startswith("The number of subtasks is 2. The positions of subtask goals are [[")
    else:
        assert first.plan.count is None and first.text.startswith("The trajectory of the end effector")


def test_annotations_replace_segmentation(demo_file: Path, tmp_path: Path) -> None:
    ann = tmp_path / "ann.json"
    segments = [{"start": 0, "end": 10, "description": "reach the cube"}, {"start": 11, "end": 20}]
    doc = {"format": "spr-annotations", "version": 1, "demos": {f"demo_{i}": segments for i in range(3)}}
    ann.write_text(json.dumps(doc))
    assert _run(str(demo_file), str(tmp_path / "out"), "--annotations", str(ann), "--no-rewind") == 0
    rec = RecordDataset(tmp_path / "out")[0]
    assert [s.description for s in rec.plan.subtasks] == ["reach the cube", "place it on the green cube"]


def test_errors_are_reported_with_exit_status(
    demo_file: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    ann = tmp_path / "bad.json"
    ann.write_text(
        json.dumps({"format": "spr-annotations", "version": 1, "demos": {"demo_0": [{"start": 0}]}})
    )
    with caplog.at_level(logging.ERROR):
        assert _run(str(demo_file), str(tmp_path / "out"), "--annotations", str(ann)) == 1
    assert "segment 0, field 'end': must be an integer frame index, actual value: None" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.ERROR):
        assert _run(str(tmp_path / "missing.hdf5"), str(tmp_path / "out2")) == 1
    assert f"curate failed: {tmp_path / 'missing.hdf5'}: no such file\n" in caplog.text
    assert not (tmp_path / "out2").exists()
    caplog.clear()
    with caplog.at_level(logging.ERROR):
        assert _run(str(tmp_path), str(tmp_path / "out2")) == 1
    assert f"curate failed: {tmp_path}: not a file\n" in caplog.text


def test_demos_without_images_curate_with_a_warning_and_train_names_the_flag(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """``spr collect --image-size 0`` demos: curate says ``spr train`` cannot use them, train says why."""
    demos = _write_demos(tmp_path / "bare.hdf5", images=False)
    with caplog.at_level(logging.WARNING):
        assert _run(str(demos), str(tmp_path / "out")) == 0
    assert (
        f"{demos} has no images (spr collect --image-size 0): the records will have none and spr train "
        "cannot use them; record with --image-size 128 (the default)"
    ) in caplog.text
    pytest.importorskip("torch")
    pytest.importorskip("safetensors")
    from spr_reference.cli import main

    caplog.clear()
    with caplog.at_level(logging.ERROR):
        assert (
            main(["train", "--data", str(tmp_path / "out"), "--out", str(tmp_path / "run"), "--quiet"]) == 1
        )
    assert (
        "has no image: its demos were recorded without images (spr collect --image-size 0); " in caplog.text
    )
    assert "record them with --image-size 128 (the default) and curate again" in caplog.text


def test_demos_with_images_curate_without_a_warning(
    demo_file: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.WARNING):
        assert _run(str(demo_file), str(tmp_path / "out")) == 0
    assert "has no images" not in caplog.text


def test_train_init_names_a_missing_checkpoint(
    demo_file: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """``spr train --init`` of a file that is not there: exit 1, the file named, nothing written."""
    pytest.importorskip("torch")
    pytest.importorskip("safetensors")
    from spr_reference.cli import main

    assert _run(str(demo_file), str(tmp_path / "out")) == 0
    missing = tmp_path / "base.safetensors"
    with caplog.at_level(logging.ERROR):
        code = main(["train", "--data", str(tmp_path / "out"), "--init", str(missing),
                     "--out", str(tmp_path / "run"), "--quiet"])  # fmt: skip
    assert code == 1
    assert "train failed: " in caplog.text and str(missing) in caplog.text
    assert not (tmp_path / "run" / "model.safetensors").exists()
