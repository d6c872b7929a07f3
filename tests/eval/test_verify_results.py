"""benchmarks/verify_results.py rebuilds the job of a recorded row, named monitor configs included."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from progress_monitor import MonitorConfig


@pytest.fixture(scope="module")
def verify(benchmark_script):
    return benchmark_script("verify_results")


ROW = {
    "job_id": "libero_object/8|nominal|spr+calibrated|0046",
    "task": "libero_object/8",
    "suite": "nominal",
    "policy": "spr+calibrated",
    "episode": 46,
    "seed": 123,
    "max_steps": 560,
    "image_size": 128,
    "checkpoints": "/somewhere/else",
    "preset": "paper",
    "log_dir": "/old/logs",
    "success": True,
}


def test_a_row_of_a_named_monitor_config_gives_back_its_name_and_config(verify) -> None:
    config = MonitorConfig.preset("paper").model_dump(mode="json")
    row = {**ROW, "monitor_config": {"name": "calibrated", **config}}
    job = verify.job_from_record(row, "/new/logs")
    name, text = job.monitor_config
    assert name == "calibrated"
    assert MonitorConfig.model_validate_json(text) == MonitorConfig.preset("paper")
    assert (job.checkpoints, job.log_dir, job.job_id) == (None, "/new/logs", ROW["job_id"])


def test_a_row_without_a_named_config_runs_without_one(verify) -> None:
    job = verify.job_from_record(dict(ROW), "/new/logs")
    assert job.monitor_config is None
    assert json.loads(json.dumps(job.seed)) == 123


@pytest.mark.parametrize(("recorded", "samples", "job_id"), [
    ({}, None, ROW["job_id"]),  # a row from before the field: the model's own multisamples
    ({"render_samples": None}, None, ROW["job_id"]),
    ({"render_samples": 0, "job_id": ROW["job_id"] + "|samples0"}, 0, ROW["job_id"] + "|samples0"),
])  # fmt: skip
def test_a_row_is_rerun_with_its_render_samples(
    verify, recorded: dict[str, object], samples: int | None, job_id: str
) -> None:
    job = verify.job_from_record({**ROW, **recorded}, "/new/logs")
    assert (job.render_samples, job.job_id) == (samples, job_id)


def test_every_recorded_row_rebuilds_its_own_job(verify) -> None:
    """The shipped results folders load and re-run as the jobs that recorded them."""
    from spr_reference.eval import load_records

    results = Path(__file__).resolve().parents[2] / "benchmarks" / "results"
    folders = sorted(p.parent for p in results.rglob("episodes.jsonl"))
    assert len(folders) >= 5
    for folder in folders:
        rows = load_records(folder)
        assert rows, folder
        for row in rows:
            job = verify.job_from_record(row, "/new/logs")
            assert (job.job_id, job.render_samples) == (row["job_id"], row.get("render_samples")), folder


@pytest.mark.parametrize(("recorded", "expected"), [
    ("benchmarks/checkpoints/kept", "benchmarks/checkpoints/kept"),  # committed here: re-run with it
    ("benchmarks/checkpoints/missing", None),  # a folder that is not here: the shipped files
    ("ckpt_v2", None),  # a scratch folder of the recording session
    (None, None),  # recorded with the shipped files
])  # fmt: skip
def test_a_row_is_rerun_with_its_checkpoints_only_when_they_are_committed(
    verify, monkeypatch: pytest.MonkeyPatch, tmp_path: Path, recorded: str | None, expected: str | None
) -> None:
    (tmp_path / "benchmarks" / "checkpoints" / "kept").mkdir(parents=True)
    monkeypatch.setattr(verify, "ROOT", tmp_path)
    job = verify.job_from_record({**ROW, "checkpoints": recorded}, "/new/logs")
    assert job.checkpoints == (None if expected is None else str(tmp_path / expected))


def test_an_absolute_checkpoint_folder_is_never_taken_for_a_committed_one(verify, tmp_path: Path) -> None:
    assert tmp_path.is_dir()
    job = verify.job_from_record({**ROW, "checkpoints": str(tmp_path)}, "/new/logs")
    assert job.checkpoints is None


def test_the_filters_pick_the_rows_and_the_summary_counts_failure_modes(
    verify, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    base = {**ROW, "status": "ok", "steps": 560, "success_step": None, "rewinds": 0, "success": False}
    rows = [
        {**base, "job_id": "a", "policy": "spr+no-monitor"},
        {**base, "job_id": "b", "policy": "spr+no-monitor", "success": True, "success_step": 90},
        {**base, "job_id": "c", "policy": "spr+calibrated"},
        {**base, "job_id": "d", "policy": "spr+no-monitor", "suite": "drop"},
    ]
    (tmp_path / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    rerun: list[str] = []

    def fake_rerun(record: dict, logs: str) -> dict:
        rerun.append(record["job_id"])
        return {**record, "failure_mode": "never grasped", "grasp": {"first_grasp": None}}

    monkeypatch.setattr(verify, "rerun", fake_rerun)
    monkeypatch.setattr(verify, "close_envs", lambda: None)
    argv = [str(tmp_path), "--policy", "spr+no-monitor", "--suite", "nominal", "--failed"]
    monkeypatch.setattr("sys.argv", ["verify_results.py", *argv])
    assert verify.main() == 0
    assert rerun == ["a"]
    out = capsys.readouterr().out
    assert "[1/1] a: same (never grasped; grasp {'first_grasp': None})" in out
    summary = json.loads(out.strip().splitlines()[-1])
    assert (summary["rows"], summary["failure_modes"]) == (1, {"libero_object/8": {"never grasped": 1}})
