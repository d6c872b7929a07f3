"""Record shards: written atomically, read back exactly, resumed after an interruption."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from progress_monitor import parse_plan
from spr_reference.curation import CurationError, CurationPipeline, RecordDataset, iter_records, write_records
from spr_reference.curation.pipeline import CuratedEpisode

from .synthetic import synthetic_episode


def _episodes(n: int = 5, images: bool = True) -> list:
    return [synthetic_episode(i, images=images, demo_id=f"demo_{i}", frames_per_phase=6) for i in range(n)]


def test_round_trip(tmp_path: Path) -> None:
    episodes = _episodes()
    pipeline = CurationPipeline()
    summary = write_records(
        episodes, tmp_path, pipeline, settings={"v": 1}, demos_per_shard=2, progress=False
    )
    assert (summary.written, summary.skipped) == (3, 0)
    expected = [rec for ep in episodes for rec in pipeline.curate(ep).records()]
    ds = RecordDataset(tmp_path)
    assert len(ds) == len(expected) == summary.records
    for i, want in enumerate(expected):
        got = ds[i]
        assert (got.demo, got.frame, got.kind, got.text, got.instruction) == (
            want.demo,
            want.frame,
            want.kind,
            want.text,
            want.instruction,
        )
        assert got.plan == want.plan == parse_plan(got.text)
        np.testing.assert_array_equal(got.actions, want.actions)
        assert got.actions.shape == (8, 7)
        if want.plan.actions is not None:
            assert want.plan.actions == want.actions
        ep = episodes[int(got.demo.split("_")[1])]
        np.testing.assert_array_equal(got.image, ep.frames[got.frame])
    assert [r.text for r in iter_records(tmp_path)] == [r.text for r in expected]
    assert ds[-1].text == expected[-1].text
    with pytest.raises(
        IndexError, match=re.escape(f"record index must be in [0, {len(ds)}), actual value: {len(ds)}")
    ):
        ds[len(ds)]
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary files left behind


def test_without_images(tmp_path: Path) -> None:
    write_records(_episodes(2, images=False), tmp_path, CurationPipeline(), settings={}, progress=False)
    assert not list(tmp_path.glob("*.npy"))
    assert RecordDataset(tmp_path)[0].image is None


class _Boom(Exception):
    pass


def test_resume_after_interruption(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    episodes = _episodes()
    pipeline = CurationPipeline()
    original = CuratedEpisode.records
    calls: list[str] = []

    def flaky(self: CuratedEpisode) -> list:
        calls.append(self.episode.demo_id)
        if self.episode.demo_id == "demo_3":
            raise _Boom
        return original(self)

    monkeypatch.setattr(CuratedEpisode, "records", flaky)
    with pytest.raises(_Boom):
        write_records(episodes, tmp_path, pipeline, settings={}, demos_per_shard=2, progress=False)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert sorted(manifest["shards"]) == ["shard-00000"]  # the interrupted shard is not listed
    assert not (tmp_path / "shard-00001.jsonl").exists()
    monkeypatch.setattr(CuratedEpisode, "records", original)
    summary = write_records(episodes, tmp_path, pipeline, settings={}, demos_per_shard=2, progress=False)
    assert (summary.written, summary.skipped) == (2, 1)
    # A damaged shard is found by its hash and rewritten.
    with open(tmp_path / "shard-00002.jsonl", "a") as fh:
        fh.write("x")
    summary = write_records(episodes, tmp_path, pipeline, settings={}, demos_per_shard=2, progress=False)
    assert (summary.written, summary.skipped) == (1, 2)
    assert len(RecordDataset(tmp_path)) == sum(len(pipeline.curate(ep).records()) for ep in episodes)


def test_fewer_demos_drop_stale_shards(tmp_path: Path) -> None:
    write_records(_episodes(5), tmp_path, CurationPipeline(), settings={}, demos_per_shard=2, progress=False)
    write_records(_episodes(2), tmp_path, CurationPipeline(), settings={}, demos_per_shard=2, progress=False)
    assert sorted(p.name for p in tmp_path.glob("shard-*")) == ["shard-00000.images.npy", "shard-00000.jsonl"]
    assert {r.demo for r in iter_records(tmp_path)} == {"demo_0", "demo_1"}


def test_settings_must_match_to_resume(tmp_path: Path) -> None:
    write_records(_episodes(1), tmp_path, CurationPipeline(), settings={"chunk": 8}, progress=False)
    with pytest.raises(CurationError, match=re.escape("holds records written with other settings")):
        write_records(_episodes(1), tmp_path, CurationPipeline(), settings={"chunk": 4}, progress=False)


def test_curation_error_names_demo_and_stops_before_the_shard(tmp_path: Path) -> None:
    episodes = _episodes(3)
    bad = episodes[1]
    episodes[1] = type(bad)(**{**bad.__dict__, "grip_pixels": np.full_like(bad.grip_pixels, np.nan)})
    with pytest.raises(CurationError, match=re.escape("demo 'demo_1': gripper track")):
        write_records(episodes, tmp_path, CurationPipeline(), settings={}, demos_per_shard=1, progress=False)
    assert sorted(json.loads((tmp_path / "manifest.json").read_text())["shards"]) == ["shard-00000"]


def test_reader_errors(tmp_path: Path) -> None:
    with pytest.raises(CurationError, match=re.escape("no manifest.json; not a records folder")):
        RecordDataset(tmp_path)


def test_skip_bad_demos_lists_them_in_the_manifest(tmp_path: Path) -> None:
    episodes = _episodes(3)
    bad = episodes[1]
    episodes[1] = type(bad)(**{**bad.__dict__, "grip_pixels": np.full_like(bad.grip_pixels, np.nan)})
    summary = write_records(
        episodes,
        tmp_path,
        CurationPipeline(),
        settings={},
        demos_per_shard=2,
        progress=False,
        skip_bad_demos=True,
    )
    assert summary.skipped_demos == ("demo_1",)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert list(manifest["shards"]["shard-00000"]["skipped"]) == ["demo_1"]
    assert {r.demo for r in iter_records(tmp_path)} == {"demo_0", "demo_2"}


def test_meta_must_be_json(tmp_path: Path) -> None:
    ep = synthetic_episode(0)
    ep = type(ep)(**{**ep.__dict__, "meta": {"when": object()}})
    with pytest.raises(CurationError, match=re.escape("demo 'demo_0': meta is not JSON-serialisable")):
        write_records([ep], tmp_path, CurationPipeline(), settings={}, progress=False)
