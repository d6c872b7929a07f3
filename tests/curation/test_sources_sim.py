"""The dataset sources on public-format files made by the harness: alignment against the physics
state, the projected gripper point on stored frames in each orientation, and ``spr curate``."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from progress_monitor import parse_plan
from spr_reference.curation import RecordDataset
from spr_reference.curation.sources import (
    LeRobotSource,
    LiberoHdf5Source,
    NoNoopsSource,
    pixels_in_orientation,
)

from .libero_fixtures import TASK

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def env() -> Any:
    from spr_reference.sim import make_env
    from spr_reference.sim.env import EnvConfig

    env = make_env(TASK, EnvConfig(image_size=128))
    env.reset(0, render=False)  # samples the scene's fixture poses, as when the demos were recorded
    yield env
    env.close()


def test_libero_frames_pair_with_the_state_before_their_action(libero_datasets: dict, env: Any) -> None:
    raw = libero_datasets["raw"][1]
    source = LiberoHdf5Source(libero_datasets["libero"])
    assert [r.demo_id for r in source.demos()] == ["demo_0", "demo_1"]
    ep = source.load(source.demos()[1])
    np.testing.assert_array_equal(ep.actions, raw.actions[1:])
    for j in (0, 40, ep.length - 1):
        env.set_state(raw.states[j + 1])  # obs[j] was recorded after actions[j]: before actions[j + 1]
        np.testing.assert_array_equal(env.render(size=128), ep.frames[j])
        np.testing.assert_allclose(env.grip_pos, ep.grip_positions[j], atol=1e-9)
        env.set_state(raw.states[j])  # the state before actions[j] is not what obs[j] shows
        assert not np.array_equal(env.render(size=128), ep.frames[j])


def test_no_noops_frames_pair_with_the_state_before_their_action(libero_datasets: dict, env: Any) -> None:
    kept = libero_datasets["kept"]
    source = NoNoopsSource(libero_datasets["no-noops"])
    refs = source.demos()
    assert [r.demo_id for r in refs] == [f"demo_{i}" for i in kept]  # the failed replay is a gap
    demo = kept[int(refs[0].demo_id.split("_")[1])]
    ep = source.load(refs[0])
    np.testing.assert_array_equal(ep.actions, demo.actions)
    # states[0] is the original demo's, from before the 10 settling steps (regenerate:145-149)
    env.set_state(demo.states[0])
    assert not np.array_equal(env.render(size=256), ep.frames[0])
    for j in (1, 40, ep.length - 1):
        env.set_state(demo.states[j])
        np.testing.assert_array_equal(env.render(size=256), ep.frames[j])


def _inside(mask: np.ndarray, col: float, row: float) -> bool:
    """Whether ``(col, row)`` lies in the convex hull of the mask's pixels (between the fingers)."""
    from scipy.spatial import Delaunay

    rows, cols = np.nonzero(mask)
    corners = np.concatenate([np.c_[cols + dx, rows + dy] for dx, dy in itertools.product((0, 1), repeat=2)])
    return bool(Delaunay(corners).find_simplex([[col, row]])[0] >= 0)


def _draw(frame: np.ndarray, col: float, row: float) -> np.ndarray:
    out = frame.copy()
    c, r = int(col), int(row)
    out[max(r - 2, 0) : r + 3, c] = (255, 0, 0)
    out[r, max(c - 2, 0) : c + 3] = (255, 0, 0)
    return out


@pytest.mark.parametrize("where", ["libero", "no-noops", "lerobot_v21"])
def test_the_projected_point_lands_on_the_gripper_in_each_orientation(
    libero_datasets: dict, tmp_path: Path, where: str
) -> None:
    import imageio.v3 as iio

    if where == "libero":
        source: Any = LiberoHdf5Source(libero_datasets["libero"])
        demo, orientation = libero_datasets["raw"][1], "opengl"
    elif where == "no-noops":
        source = NoNoopsSource(libero_datasets["no-noops"])
        demo, orientation = next(iter(libero_datasets["kept"].values())), "opengl"
    else:
        source = LeRobotSource(libero_datasets["lerobot_v21"])
        demo, orientation = next(iter(libero_datasets["kept"].values())), "rot180"
    ref = source.demos()[-1]
    ep = source.load(ref)
    # LeRobot: decoded from the AV1 mp4, already turned 180 degrees; else the file's upside-down frames
    stored = ep.frames if where == "lerobot_v21" else demo.agentview
    size = stored.shape[1]
    # Episode frame k is the file's obs[k] (LIBERO's shift pairs it with actions[k + 1] only), so
    # the masks and the harness's grip pixels, recorded with obs[k], index the episode directly.
    policy = ep.camera.to_pixels(ep.grip_positions)
    points = pixels_in_orientation(policy, orientation, size, size)
    wrong = pixels_in_orientation(policy, "rot180" if orientation == "opengl" else "opengl", size, size)
    hits = misses = 0
    for k, mask in sorted(demo.extras["masks"].items()):
        if k >= ep.length:
            continue
        # the harness's own projection (LeRobot keeps float32 positions: a thousandth of a pixel)
        np.testing.assert_allclose(policy[k], demo.extras["grip_pixels"][k], atol=1e-3)
        frame_mask = mask if orientation == "opengl" else mask[::-1, ::-1]
        col, row = points[k]
        iio.imwrite(tmp_path / f"{where}-{k:03d}.png", _draw(stored[k], col, row))
        assert _inside(frame_mask, col, row), f"frame {k}: ({col:.1f}, {row:.1f}) is off the gripper"
        hits += 1
        misses += not _inside(frame_mask, *wrong[k])  # the point in the other orientation misses
    assert hits >= 5 and misses == hits


def test_curate_every_source(libero_datasets: dict, tmp_path: Path) -> None:
    from spr_reference.cli import main

    for where in ("libero", "no-noops", "lerobot_v21", "lerobot_v30"):
        out = tmp_path / where
        path = libero_datasets[where].parent if where in ("libero", "no-noops") else libero_datasets[where]
        assert main(["curate", str(path), str(out), "--quiet", "--skip-bad-demos"]) == 0, where
        ds = RecordDataset(out)
        manifest = json.loads((out / "manifest.json").read_text())
        skipped = [d for shard in manifest["shards"].values() for d in shard["skipped"]]
        assert skipped == (["demo_0"] if where == "libero" else []), where  # cut short: no grasp
        counts = [ds[i].plan.count for i in range(len(ds)) if ds[i].kind == "forward"]
        assert any(b > a for a, b in itertools.pairwise(counts)), where  # the re-grasp's regression
        for i in range(len(ds)):
            assert parse_plan(ds[i].text) == ds[i].plan
    sprvla = tmp_path / "sprvla"
    assert (
        main(
            ["curate", str(libero_datasets["no-noops"].parent), str(sprvla), "--format", "sprvla", "--quiet"]
        )
        == 0
    )
    assert list((sprvla / "libero_spatial" / "train").glob("*.parquet"))
