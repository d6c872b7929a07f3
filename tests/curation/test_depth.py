"""Depth codes (quantiser, grid), and depth and wrist frames through curation and the record files."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import parse_plan
from spr_reference.curation import CurationError, CurationPipeline, DemoEpisode, RecordDataset, write_records
from spr_reference.curation.depth import (
    DEPTH_FAR,
    DEPTH_LEVELS,
    DEPTH_NEAR,
    DepthCodes,
    cell_medians,
    depth_from_codes,
    quantise_depth,
)

from .synthetic import synthetic_episode

BIN = (DEPTH_FAR - DEPTH_NEAR) / DEPTH_LEVELS
ranges = st.tuples(st.floats(0.0, 5.0), st.floats(0.01, 5.0)).map(lambda t: (t[0], t[0] + t[1]))


@given(st.lists(st.floats(-10.0, 100.0), min_size=1, max_size=50), ranges)
def test_codes_are_in_range_and_monotone(depths: list[float], bounds: tuple[float, float]) -> None:
    d = np.sort(np.array(depths))
    codes = quantise_depth(d, *bounds)
    assert codes.dtype == np.int64
    assert ((codes >= 0) & (codes <= 127)).all()
    assert (np.diff(codes) >= 0).all()  # nearer never gets a larger code


@given(st.floats(DEPTH_NEAR, DEPTH_FAR))
def test_inverse_is_within_half_a_bin(depth: float) -> None:
    back = depth_from_codes(quantise_depth(depth))
    assert abs(float(back) - depth) <= BIN / 2 + 1e-9


@given(st.integers(0, 127), ranges)
def test_codes_of_bin_centres_come_back(code: int, bounds: tuple[float, float]) -> None:
    assert int(quantise_depth(depth_from_codes(code, *bounds), *bounds)) == code


@pytest.mark.parametrize(
    ("metres", "code"),
    [(0.0, 0), (DEPTH_NEAR, 0), (DEPTH_NEAR + BIN * 0.99, 0), (DEPTH_NEAR + BIN * 1.01, 1),
     (DEPTH_FAR - BIN * 0.5, 127), (DEPTH_FAR, 127), (50.0, 127), (np.inf, 127)],
)  # fmt: skip
def test_quantiser_boundaries(metres: float, code: int) -> None:
    assert int(quantise_depth(metres)) == code


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda: quantise_depth(1.0, 2.0, 1.0),
            "the depth range must satisfy 0 <= near < far, actual value: (2.0, 1.0)",
        ),
        (lambda: quantise_depth(np.array([1.0, np.nan])), "depth must not be NaN"),
        (
            lambda: depth_from_codes(np.array([3, 128])),
            "depth codes must be in [0, 127], actual range: [3, 128]",
        ),
        (
            lambda: DepthCodes(grid=17),
            "the depth grid must be in [1, 16] (at most 256 codes), actual value: 17",
        ),
        (
            lambda: cell_medians(np.ones((2, 4, 4)), 5),
            "a 5 x 5 depth grid needs maps of at least 5 px, actual: 4 x 4",
        ),
        (
            lambda: cell_medians(np.ones((4, 4)), 2),
            "depth maps must have shape (T, H, W), actual shape: (4, 4)",
        ),
    ],
)
def test_quantiser_errors(call, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        call()


def test_grid_cells_are_row_major_medians() -> None:
    depth = np.zeros((1, 6, 9))
    for i in range(3):
        for j in range(3):
            depth[0, 2 * i : 2 * i + 2, 3 * j : 3 * j + 3] = 0.5 + 0.1 * (3 * i + j)
    depth[0, 0, 0] = 100.0  # one outlier pixel does not move a median
    assert np.allclose(cell_medians(depth, 3)[0], 0.5 + 0.1 * np.arange(9))
    codes = DepthCodes(grid=3).codes(depth)
    assert codes.shape == (1, 9) and codes[0].tolist() == quantise_depth(0.5 + 0.1 * np.arange(9)).tolist()
    # uneven splits: a 7-row map in a 2-row grid gives cells of 3 and 4 rows
    assert cell_medians(np.arange(7.0)[None, :, None].repeat(2, 2), 2)[0].tolist() == [1.0, 1.0, 4.5, 4.5]


def _with_depth(ep: DemoEpisode, *, wrist: bool = True, size: int = 20) -> DemoEpisode:
    """The episode with depth maps that change per frame (and wrist frames)."""
    rng = np.random.default_rng(7)
    t = np.arange(ep.length, dtype=np.float32)[:, None, None]
    depth = 0.4 + 0.01 * t + rng.uniform(0.0, 1.5, size=(1, size, size)).astype(np.float32)
    frames = rng.integers(0, 255, size=(ep.length, size, size, 3), dtype=np.uint8) if wrist else None
    return dataclasses.replace(ep, depth=depth, wrist_frames=frames)


def test_every_record_carries_the_depth_codes_of_its_frame() -> None:
    ep = _with_depth(synthetic_episode(0, n_goals=2, images=True))
    curated = CurationPipeline().curate(ep)
    expected = DepthCodes().codes(ep.depth)
    assert curated.depth_codes is not None and curated.depth_codes.shape == (ep.length, 100)
    records = curated.records()
    assert {r.kind for r in records} == {"forward", "rewind"}
    for rec in records:
        assert rec.plan.depth == tuple(expected[rec.frame].tolist())  # rewind: the frame it shows
        assert rec.text.startswith("The depth map of the first image is <DEPTH_START><DEPTH_")
        assert parse_plan(rec.text) == rec.plan
    small = CurationPipeline(depth=DepthCodes(grid=4, near=0.5, far=1.5)).curate(ep).records()
    assert all(len(r.plan.depth) == 16 for r in small)


def test_episodes_without_depth_curate_exactly_as_before(episode: DemoEpisode) -> None:
    with_codes, without = CurationPipeline().curate(episode), CurationPipeline(depth=None).curate(episode)
    assert with_codes.depth_codes is None
    assert with_codes.records() == without.records()
    assert all(r.plan.depth is None for r in with_codes.records())
    ep = _with_depth(episode)  # depth=None leaves the depth maps unused
    assert CurationPipeline(depth=None).curate(ep).records() == without.records()


def test_episode_validates_depth_and_wrist(episode: DemoEpisode) -> None:
    n = episode.length
    with pytest.raises(CurationError, match=re.escape("demo 'demo_0': depth must have 54 frames")):
        dataclasses.replace(episode, depth=np.ones((n - 1, 4, 4)))
    bad = np.ones((n, 4, 4))
    bad[3, 1, 1] = np.nan
    with pytest.raises(CurationError, match=re.escape("depth must be finite and >= 0")) as info:
        dataclasses.replace(episode, depth=bad)
    assert (info.value.demo, info.value.frame) == ("demo_0", 3)
    with pytest.raises(CurationError, match=re.escape("wrist_frames must be a (T, H, W, 3) uint8 array")):
        dataclasses.replace(episode, wrist_frames=np.ones((n, 4, 4, 3)))
    with pytest.raises(CurationError, match=re.escape("depth codes: a 10 x 10 depth grid needs maps")):
        CurationPipeline().curate(dataclasses.replace(episode, depth=np.ones((n, 4, 4))))


def test_records_round_trip_with_depth_and_wrist(tmp_path: Path) -> None:
    episodes = [_with_depth(synthetic_episode(i, images=True, demo_id=f"demo_{i}", frames_per_phase=6))
                for i in range(3)]  # fmt: skip
    pipeline = CurationPipeline(depth=DepthCodes(grid=5))
    write_records(episodes, tmp_path, pipeline, settings={}, demos_per_shard=2, progress=False)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    files = manifest["shards"]["shard-00000"]["files"]
    assert set(files) == {"shard-00000.jsonl", "shard-00000.images.npy", "shard-00000.wrist.npy"}
    assert np.load(tmp_path / "shard-00001.wrist.npy").shape[1:] == (20, 20, 3)
    expected = [rec for ep in episodes for rec in pipeline.curate(ep).records()]
    ds = RecordDataset(tmp_path)
    assert len(ds) == len(expected)
    for i, want in enumerate(expected):
        got = ds[i]
        ep = episodes[int(got.demo.split("_")[1])]
        assert got.plan == want.plan and len(got.plan.depth) == 25 and got.text == want.text
        np.testing.assert_array_equal(got.wrist_image, ep.wrist_frames[got.frame])
        np.testing.assert_array_equal(got.image, ep.frames[got.frame])


def test_no_wrist_leaves_the_wrist_frames_out(tmp_path: Path) -> None:
    episodes = [_with_depth(synthetic_episode(0, images=True, frames_per_phase=6))]
    write_records(episodes, tmp_path, CurationPipeline(), settings={}, progress=False, wrist=False)
    assert not list(tmp_path.glob("*.wrist.npy"))
    rec = RecordDataset(tmp_path)[0]
    assert rec.wrist_image is None and rec.image is not None and len(rec.plan.depth) == 100


def test_a_shard_may_not_mix_demos_with_and_without_wrist_frames(tmp_path: Path) -> None:
    episodes = [_with_depth(synthetic_episode(0, images=True)), synthetic_episode(1, images=True)]
    with pytest.raises(CurationError, match="shard shard-00000 mixes demos with and without wrist frames"):
        write_records(episodes, tmp_path, CurationPipeline(), settings={}, progress=False)


@settings(max_examples=20, deadline=None)
@given(st.integers(1, 6), st.integers(6, 30), st.integers(6, 30))
def test_grid_codes_have_grid_squared_entries(grid: int, height: int, width: int) -> None:
    depth = np.random.default_rng(grid).uniform(0.0, 4.0, size=(3, height, width))
    codes = DepthCodes(grid=grid).codes(depth)
    assert codes.shape == (3, grid * grid) and ((codes >= 0) & (codes <= 127)).all()


def _demo_file(path: Path, *, depth: bool) -> Path:
    pytest.importorskip("h5py")
    from spr_reference.demos.recording import DEPTH_KEY, WRIST_KEY, DemoWriter

    settings = {"task": {"family": "robosuite", "env_class": "Stack", "name": "stack"}}
    with DemoWriter(path, task="stack", instruction="stack the cubes", env_args=settings) as w:
        for seed in range(2):
            ep = synthetic_episode(seed, frames_per_phase=8, images=True, size=16)
            n = ep.length
            obs = {"eef_pos": np.zeros((n, 3)), "eef_quat": np.zeros((n, 4)), "joint_pos": np.zeros((n, 7)),
                   "gripper_qpos": np.zeros((n, 2)), "agentview_image": ep.frames,
                   "grip_pixel": np.floor(ep.grip_pixels).astype(np.int16)}  # fmt: skip
            if depth:
                obs[DEPTH_KEY] = np.random.default_rng(seed).uniform(0.4, 2.0, (n, 16, 16)).astype(np.float16)
                obs[WRIST_KEY] = ep.frames[:, ::-1].copy()
            w.add(
                np.zeros((n, 4)), ep.actions, obs, success=True, init_state=seed, instruction=ep.instruction
            )
    return path


def _curate(*args: str) -> int:
    from spr_reference.cli import main

    return main(["curate", *args, "--quiet"])


@pytest.mark.parametrize(
    ("options", "grid", "wrist"),
    [((), 10, True), (("--depth-grid", "4", "--depth-range", "0.5", "1.5"), 4, True),
     (("--no-wrist",), 10, False), (("--depth-grid", "0"), 0, True)],
)  # fmt: skip
def test_cli_depth_and_wrist_options(
    tmp_path: Path, options: tuple[str, ...], grid: int, wrist: bool
) -> None:
    from spr_reference.curation import read_hdf5_episodes

    demos = _demo_file(tmp_path / "d.hdf5", depth=True)
    out = tmp_path / "out"
    assert _curate(str(demos), str(out), *options) == 0
    ds = RecordDataset(out)
    rec = ds[0]
    assert (0 if rec.plan.depth is None else len(rec.plan.depth)) == grid * grid
    assert (rec.wrist_image is not None) == wrist and bool(list(out.glob("*.wrist.npy"))) == wrist
    assert ds.settings["wrist"] == wrist and ds.settings["depth_grid"] == grid
    if grid == 4:  # the documented quantiser, on the demo's first depth map
        ep = read_hdf5_episodes(demos)[0]
        assert list(rec.plan.depth) == DepthCodes(4, 0.5, 1.5).codes(ep.depth[:1])[0].tolist()
        assert ds.settings["depth_range"] == [0.5, 1.5]


def test_cli_settings_of_demos_without_depth_are_unchanged(tmp_path: Path) -> None:
    demos = _demo_file(tmp_path / "d.hdf5", depth=False)
    assert _curate(str(demos), str(tmp_path / "out")) == 0
    settings = RecordDataset(tmp_path / "out").settings
    assert not {"depth_grid", "depth_range", "wrist"} & set(settings)
    assert _curate(str(demos), str(tmp_path / "out"), "--depth-grid", "4") == 0  # resumes: nothing changes


def test_cli_rejects_a_bad_depth_grid(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    demos = _demo_file(tmp_path / "d.hdf5", depth=True)
    assert _curate(str(demos), str(tmp_path / "out"), "--depth-grid", "20") == 1
    assert "the depth grid must be in [1, 16] (at most 256 codes), actual value: 20" in caplog.text
