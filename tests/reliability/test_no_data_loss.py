"""Items 3, 4, 6, 8 and 14 of issue 15: curate and collect never delete what they must not."""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import pytest

pytest.importorskip("h5py")

from progress_monitor.atomic import atomic_path, atomic_write, remove_stale_temps, temp_path
from spr_reference.cli import main

from ._files import write_demo_file


def curate(*argv: str) -> int:
    return main(["curate", *argv, "--quiet"])


@pytest.fixture
def records(tmp_path: Path) -> Path:
    out = tmp_path / "records"
    assert curate(str(write_demo_file(tmp_path / "demos.hdf5")), str(out)) == 0
    return out


def test_item3_overwrite_never_deletes_a_folder_holding_the_input(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    folder = tmp_path / "work"
    demos = write_demo_file(folder / "demos.hdf5")
    assert curate(str(demos), str(folder)) == 0  # a records folder that also holds its input
    assert curate(str(demos), str(folder), "--overwrite", "--chunk", "4") == 1
    assert demos.is_file() and (folder / "manifest.json").is_file()
    assert f"--overwrite: {folder} holds the input {demos}; refusing to delete it" in caplog.text


def test_item3_overwrite_refuses_a_folder_that_is_not_ours(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    demos = write_demo_file(tmp_path / "demos.hdf5")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("precious")
    assert curate(str(demos), str(mine), "--overwrite") == 1
    assert (mine / "notes.txt").read_text() == "precious"
    assert (
        f"--overwrite: {mine} is not a records folder (no manifest.json); refusing to delete it"
        in caplog.text
    )


def test_item3_overwrite_validates_the_input_first(records: Path, tmp_path: Path) -> None:
    before = sorted(p.name for p in records.iterdir())
    assert curate(str(tmp_path / "missing.hdf5"), str(records), "--overwrite") == 1
    bad = tmp_path / "bad.hdf5"
    bad.write_bytes(b"not hdf5")
    assert curate(str(bad), str(records), "--overwrite") == 1
    assert sorted(p.name for p in records.iterdir()) == before


def test_item3_overwrite_replaces_our_records(records: Path, tmp_path: Path) -> None:
    (records / "shard-00000.jsonl").write_text("stale")
    assert curate(str(tmp_path / "demos.hdf5"), str(records), "--overwrite", "--chunk", "4") == 0
    assert json.loads((records / "manifest.json").read_text())["settings"]["chunk"] == 4


@pytest.mark.parametrize(
    "name", ["../victim.txt", "ABSOLUTE", "shard-00000.jsonl/../../victim.txt", "notes.txt"]
)
def test_item4_a_tampered_manifest_never_reaches_outside(
    records: Path, tmp_path: Path, name: str, caplog: pytest.LogCaptureFixture
) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    name = str(victim) if name == "ABSOLUTE" else name
    manifest = json.loads((records / "manifest.json").read_text())
    # a stale shard (beyond the input) whose files a rerun would delete
    manifest["shards"]["shard-00009"] = {
        "demos": ["x"],
        "records": 1,
        "skipped": {},
        "files": {name: {"bytes": 7, "sha256": "0"}},
    }
    (records / "manifest.json").write_text(json.dumps(manifest))
    assert curate(str(tmp_path / "demos.hdf5"), str(records)) == 1
    assert victim.read_text() == "keep me"
    assert "names a file that is not one of its own" in caplog.text


def test_item6_collect_refuses_an_existing_out(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    out = write_demo_file(tmp_path / "demos.hdf5")
    data = out.read_bytes()
    assert main(["collect", "--task", "lift", "--episodes", "1", "--out", str(out), "--quiet"]) == 2
    assert out.read_bytes() == data
    assert f"{out} already exists; pass --overwrite to replace it" in caplog.text
    assert main(["collect", "--task", "lift", "--out", str(tmp_path), "--quiet"]) == 2


def test_item8_atomic_writes_and_stale_temp_files(tmp_path: Path) -> None:
    target = tmp_path / "results.md"
    atomic_write(target, "old")

    def killed() -> None:
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")

    with pytest.raises(RuntimeError, match="killed"):
        killed()
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["results.md"]
    dead = tmp_path / ".shard-00001.jsonl.999999999.tmp"  # no process has this pid
    dead.write_text("torn")
    mine = temp_path(tmp_path / "x.png", keep_suffix=True)  # a live process's (ours): kept
    mine.write_text("in progress")
    other = tmp_path / ".not-ours.tmp"
    other.write_text("x")
    assert remove_stale_temps(tmp_path) == [dead]
    assert mine.exists() and other.exists() and mine.name == f".x.png.{os.getpid()}.tmp.png"


def test_item8_curate_resume_removes_stale_temp_files(records: Path, tmp_path: Path) -> None:
    torn = records / ".shard-00000.jsonl.999999999.tmp"
    torn.write_text("torn by kill -9")
    assert curate(str(tmp_path / "demos.hdf5"), str(records)) == 0
    assert not torn.exists()


def test_item14_curate_never_opens_a_task_file_named_inside_the_demo_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from spr_reference.curation import task_structure_from_settings

    crafted = tmp_path / "crafted.bddl"
    crafted.write_text("(define (problem x) (:goal (And (On akita_black_bowl_1 plate_1))))")
    settings = {"task": {"family": "libero", "name": "no_such_suite/0", "bddl_file": str(crafted)}}
    opened: list[str] = []
    real_open = open

    def spy(file: object, *args: object, **kwargs: object) -> object:
        opened.append(str(file))
        return real_open(file, *args, **kwargs)  # type: ignore[call-overload]

    monkeypatch.setattr("builtins.open", spy)
    assert task_structure_from_settings(settings) is None
    assert str(crafted) not in opened
    demos = write_demo_file(tmp_path / "demos.hdf5", env_args=settings)
    with caplog.at_level(logging.INFO):
        curate(str(demos), str(tmp_path / "out"))
    assert str(crafted) not in opened


def test_item3_overwrite_accepts_our_sprvla_layout_too(tmp_path: Path) -> None:
    from spr_reference.curation.cli import clear_records_folder
    from spr_reference.curation.sprvla import FORMAT, FORMAT_VERSION

    out = tmp_path / "sprvla"
    (out / "libero_object" / "train").mkdir(parents=True)
    (out / "manifest.json").write_text(json.dumps({"format": FORMAT, "version": FORMAT_VERSION}))
    clear_records_folder(out, keep=[tmp_path / "demos.hdf5"])
    assert not out.exists()
