"""``spr curate`` on the datasets people already have (the scene lookup faked: no simulator)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from progress_monitor import parse_plan
from spr_reference.cli import main
from spr_reference.curation import RecordDataset
from spr_reference.curation.sprvla import iter_sprvla

from .dataset_writers import write_lerobot_v30, write_libero_hdf5, write_nonoops_hdf5
from .synthetic_sources import (
    BDDL,
    BDDL_CONTENT,
    INSTRUCTION,
    NAME,
    FakeScenes,
    lerobot_episode,
    synthetic_libero_demo,
)
from .test_sprvla import public_action_tokens


@pytest.fixture(autouse=True)
def fake_scenes(monkeypatch: pytest.MonkeyPatch) -> None:
    import spr_reference.curation.sources.lerobot as lerobot
    import spr_reference.curation.sources.libero_hdf5 as libero_hdf5

    monkeypatch.setattr(libero_hdf5, "LiberoScenes", FakeScenes)
    monkeypatch.setattr(lerobot, "LiberoScenes", FakeScenes)


@pytest.fixture
def datasets(tmp_path: Path) -> dict[str, Path]:
    demos = [synthetic_libero_demo(i, kind) for i, kind in enumerate(("plain", "drop"))]
    libero = tmp_path / "libero_spatial" / f"{NAME}_demo.hdf5"
    libero.parent.mkdir()
    write_libero_hdf5(
        libero,
        demos,
        instruction=INSTRUCTION,
        bddl_file_name=BDDL,
        bddl_content=BDDL_CONTENT,
        problem_name="p",
    )
    nonoops = tmp_path / "libero_spatial_no_noops" / f"{NAME}_demo.hdf5"
    nonoops.parent.mkdir()
    write_nonoops_hdf5(nonoops, {0: demos[0], 3: demos[1]})
    write_lerobot_v30(tmp_path / "lerobot", [lerobot_episode(d) for d in demos])
    return {"libero": libero.parent, "no-noops": nonoops.parent, "lerobot": tmp_path / "lerobot"}


@pytest.mark.parametrize("kind", ["libero", "no-noops", "lerobot"])
def test_curate_detects_each_source_and_resumes(datasets: dict[str, Path], tmp_path: Path, kind: str) -> None:
    out = tmp_path / f"out-{kind}"
    args = ["curate", str(datasets[kind]), str(out), "--quiet", "--demos-per-shard", "1"]
    assert main([*args, "--preview", "1"]) == 0
    ds = RecordDataset(out)
    assert ds.settings["source"]["format"] == kind and len(ds) > 0
    for i in range(len(ds)):
        rec = ds[i]
        assert parse_plan(rec.text) == rec.plan and rec.image is not None and rec.wrist_image is not None
    before = json.loads((out / "manifest.json").read_text())
    assert main([*args, "--source", kind]) == 0  # resumed: nothing rewritten
    assert json.loads((out / "manifest.json").read_text()) == before
    assert main([*args, "--chunk", "4"]) == 1  # other settings: refused


def test_curate_writes_sprvla_with_tokens(datasets: dict[str, Path], tmp_path: Path) -> None:
    vocab = tmp_path / "vocab.json"
    vocab.write_text(json.dumps({chr(0x4E00 + i): i for i in range(151643 - 256, 151643)}))
    out = tmp_path / "sprvla"
    assert (
        main(
            [
                "curate",
                str(datasets["no-noops"]),
                str(out),
                "--format",
                "sprvla",
                "--action-vocab",
                str(vocab),
                "--quiet",
            ]
        )
        == 0
    )
    assert sorted(p.name for p in (out / "libero_spatial" / "train").iterdir()) == ["shard-00000.parquet"]
    stats = json.loads((out / "dataset_statistics.json").read_text())
    assert list(stats) == ["libero_spatial_no_noops_modified"]
    examples = list(iter_sprvla(out, "libero_spatial"))
    assert {e["row"]["demo"] for e in examples} == {"demo_0", "demo_3"}
    assert all(len(public_action_tokens(e["answers"])) == 8 for e in examples)  # K = 8 token rows


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--track", "template"], "--track template is only for harness demo files"),
        (["--format", "sprvla", "--action-vocab", "VOCAB"], "must be a JSON object of token -> id"),
    ],
)
def test_curate_source_errors_are_reported(
    datasets: dict[str, Path],
    tmp_path: Path,
    caplog: pytest.LogCaptureFixture,
    extra: list[str],
    message: str,
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    extra = [str(bad) if e == "VOCAB" else e for e in extra]
    with caplog.at_level(logging.ERROR, logger="spr.curate"):
        assert main(["curate", str(datasets["libero"]), str(tmp_path / "o"), "--quiet", *extra]) == 1
    assert message in caplog.text
