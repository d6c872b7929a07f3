"""End to end on tiny demos recorded by the harness: HDF5 input, exact track, CLI, resume, locator."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from progress_monitor import parse_plan
from spr_reference.curation import (
    CameraProjection,
    CurationPipeline,
    GoalSpec,
    RecordDataset,
    TemplateLocator,
    read_hdf5_episodes,
)

pytestmark = pytest.mark.sim


def test_hdf5_episodes(sim_demos: Path) -> None:
    from spr_reference.demos.recording import read_demos

    demos = read_demos(sim_demos).demos
    episodes = read_hdf5_episodes(sim_demos)
    assert [ep.demo_id for ep in episodes] == [d.name for d in demos]
    for ep, demo in zip(episodes, demos, strict=True):
        np.testing.assert_array_equal(ep.actions, demo.actions)
        np.testing.assert_array_equal(ep.grip_pixels, demo.obs["grip_pixel"])
        assert ep.frames is not None and ep.frames.shape[1:] == (128, 128, 3)
        assert ep.task is not None and ep.task.goals == (GoalSpec("lift", "red cube"),)
        curated = CurationPipeline().curate(ep)
        assert [s.kind for s in curated.segments] == ["grasp", "hold"]
        assert [s.description for s in curated.segments] == ["pick up the red cube", "lift it up"]


def test_projection_matrix_reproduces_the_recorded_track(sim_demos: Path) -> None:
    from spr_reference.demos.recording import read_demos
    from spr_reference.sim.env import EnvConfig, make_env

    demo = read_demos(sim_demos).demos[0]
    env = make_env("lift", EnvConfig(image_size=128))
    try:
        env.reset(demo.states[0], render=False)  # a fresh state (init_state -1): its recorded flat state
        camera = CameraProjection.from_camera_model(env.camera_model(), 128, 128)
    finally:
        env.close()
    grid = np.floor(camera.to_grid(demo.obs["eef_pos"])).astype(int)
    np.testing.assert_array_equal(grid, demo.obs["grip_pixel"])


def test_cli_curate_resume_and_preview(sim_demos: Path, tmp_path: Path) -> None:
    from spr_reference.cli import main

    out = tmp_path / "records"
    args = ["curate", str(sim_demos), str(out), "--demos-per-shard", "1", "--quiet"]
    assert main([*args, "--preview", "2"]) == 0
    ds = RecordDataset(out)
    assert len(ds) > 0
    for i in range(len(ds)):
        rec = ds[i]
        assert parse_plan(rec.text) == rec.plan
        assert rec.image is not None and rec.image.shape == (128, 128, 3)
    assert len(list((out / "preview").glob("*.png"))) == 2
    (out / "shard-00001.jsonl").unlink()  # as if interrupted before the second shard
    before = json.loads((out / "manifest.json").read_text())
    assert main(args) == 0
    after = json.loads((out / "manifest.json").read_text())
    assert after["shards"]["shard-00000"] == before["shards"]["shard-00000"]
    assert len(RecordDataset(out)) == len(ds)
    assert main([*args, "--chunk", "4"]) == 1  # other settings: refused, not mixed


def test_template_locator_on_rendered_frames(sim_demos: Path) -> None:
    calib, test = read_hdf5_episodes(sim_demos)
    locator = TemplateLocator.fit(calib.frames, calib.grip_pixels * 128 / 256)
    found = locator.locate(test.frames) * 256 / 128
    error = np.linalg.norm(found - (test.grip_pixels + 0.5), axis=1)
    assert np.median(error) < 4.0  # grid pixels (the 256 grid)


def test_cli_template_track(sim_demos: Path, tmp_path: Path) -> None:
    from spr_reference.cli import main

    out = tmp_path / "located"
    assert (
        main(
            ["curate", str(sim_demos), str(out), "--track", "template", "--calibration-demos", "1", "--quiet"]
        )
        == 0
    )
    exact = tmp_path / "exact"
    assert main(["curate", str(sim_demos), str(exact), "--quiet"]) == 0
    located, truth = RecordDataset(out), RecordDataset(exact)
    assert len(located) == len(truth)
    errors = [
        np.hypot(*(np.array(a.plan.trajectory[0]) - np.array(b.plan.trajectory[0])))
        for a, b in zip(
            iter(located[i] for i in range(len(located))),
            iter(truth[i] for i in range(len(truth))),
            strict=True,
        )
        if a.demo == "demo_1"
    ]
    assert np.median(errors) < 5.0
