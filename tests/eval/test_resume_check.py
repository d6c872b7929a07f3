"""Resuming ``spr eval --out DIR`` refuses rows recorded with other episode-defining settings.

No simulator runs: the runner is stubbed with rows shaped as ``run_job`` writes them.
"""

from __future__ import annotations

import json
import re
import shlex
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from progress_monitor import MonitorConfig
from spr_reference.cli import main
from spr_reference.eval import EpisodeJob, EvalConfig, evaluate, load_records, plan_jobs
from spr_reference.eval import report as report_module
from spr_reference.eval import run as run_module
from spr_reference.eval.episode import episode_seed
from spr_reference.eval.policies import default_checkpoint_dir
from spr_reference.eval.resume import COMPARED, ResumeMismatchError, planned_fields, row_mismatch
from spr_reference.model.checkpoint_files import file_sha256

pytest.importorskip("robosuite")

ROOT = Path(__file__).resolve().parents[2]
LIFT_SHA = file_sha256(default_checkpoint_dir() / "lift.safetensors")
CAL = MonitorConfig.preset("paper")
CAL_LONGER = MonitorConfig.model_validate(
    {**CAL.model_dump(), "rewind": {**CAL.rewind.model_dump(), "steps": 5}}
)
CAL_WIDER = MonitorConfig.model_validate(
    {**CAL.model_dump(), "detectors": [{**CAL.detectors[0].model_dump(), "window": 3}, CAL.detectors[1]]}
)


def _config(out: Path, **kw: Any) -> EvalConfig:
    base: dict[str, Any] = dict(
        tasks=["lift"], suites=["nominal"], policies=["spr"], episodes=2, out=out, progress=False
    )
    return EvalConfig(**{**base, **kw})


def _row(job: EpisodeJob, sha: str | None = LIFT_SHA, status: str = "ok") -> dict[str, Any]:
    """A record as ``run_job`` writes it (the fields the resume check reads)."""
    named = None if job.monitor_config is None else {"name": job.monitor_config[0],
                                                      **json.loads(job.monitor_config[1])}  # fmt: skip
    fields = {k: v for k, v in asdict(job).items() if k != "monitor_config"}
    return {"job_id": job.job_id, **fields, "monitor_config": named, "checkpoint_sha256": sha,
            "status": status, "success": False, "steps": 9, "rewinds": 0, "model_key": "k"}  # fmt: skip


@pytest.fixture
def runner(monkeypatch: pytest.MonkeyPatch) -> list[list[str]]:
    """Stub the workers and the report; returns the job ids of every run, one list per call."""
    ran: list[list[str]] = []

    def fake_run_jobs(jobs: list[EpisodeJob], **kw: Any) -> list[dict[str, Any]]:
        ran.append([j.job_id for j in jobs])
        return [_row(j, sha=planned_fields(j).get("checkpoint_sha256")) for j in jobs]

    monkeypatch.setattr(run_module, "run_jobs", fake_run_jobs)
    monkeypatch.setattr(report_module, "write_report", lambda records, out, **kw: {"rows": len(records)})
    return ran


def _record(out: Path, rows: list[dict[str, Any]]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def _message(
    out: Path, field: str, recorded: Any, planned: Any, option: str, count: int = 2, policy: str = "spr"
) -> str:
    rows = "1 recorded episode is" if count == 1 else f"{count} recorded episodes are"
    them = "it" if count == 1 else "them"
    return (
        f"{out}: {rows} not the run asked for (resuming would report {them} as its own); "
        f"the first, 'lift|nominal|{policy}|0000', was recorded with {field} {recorded!r} where this "
        f"run plans {planned!r} (set by {option}); pass another --out, or the settings the folder "
        "was recorded with"
    )


SEED_0, SEED_1 = episode_seed(0, "lift", "nominal", 0), episode_seed(1, "lift", "nominal", 0)
MISMATCHES = [
    # (recorded settings, resumed settings, field, recorded value, planned value, option)
    ({}, {"steps_factor": 2}, "max_steps", 150, 300, "--max-steps/--steps-factor"),
    ({"steps_factor": 2}, {}, "max_steps", 300, 150, "--max-steps/--steps-factor"),
    ({}, {"max_steps": 151}, "max_steps", 150, 151, "--max-steps/--steps-factor"),
    ({}, {"image_size": 64}, "image_size", 128, 64, "--image-size"),
    ({}, {"seed": 1}, "seed", SEED_0, SEED_1, "--seed"),
    ({}, {"preset": "sprvla"}, "preset", "paper", "sprvla", "--preset"),
    ({"policies": ["spr+cal"], "monitor_configs": {"cal": CAL}},
     {"policies": ["spr+cal"], "monitor_configs": {"cal": CAL_LONGER}},
     "monitor_config.rewind.steps", 3, 5, "--monitor-config"),
    ({"policies": ["spr+cal"], "monitor_configs": {"cal": CAL}},
     {"policies": ["spr+cal"], "monitor_configs": {"cal": CAL_WIDER}},
     "monitor_config.detectors.0.window", 4, 3, "--monitor-config"),
    ({"policies": ["spr+paper"], "monitor_configs": {"paper": CAL_LONGER}}, {"policies": ["spr+paper"]},
     "monitor_config", "paper", None, "--monitor-config"),  # a named config shadowing the preset, then not
]  # fmt: skip


@pytest.mark.parametrize(
    ("before", "after", "field", "recorded", "planned", "option"),
    MISMATCHES,
    ids=[f"{m[2]}-{i}" for i, m in enumerate(MISMATCHES)],
)
def test_a_resume_with_another_setting_is_refused_before_anything_runs(
    tmp_path: Path, runner: list[list[str]], before: dict[str, Any], after: dict[str, Any],
    field: str, recorded: Any, planned: Any, option: str,
) -> None:  # fmt: skip
    evaluate(_config(tmp_path, **before))
    lines = (tmp_path / "episodes.jsonl").read_text()
    policy = (after.get("policies") or ["spr"])[0]
    message = _message(tmp_path, field, recorded, planned, option, policy=policy)
    for report_only in (False, True):
        with pytest.raises(ResumeMismatchError, match=re.escape(message)) as caught:
            evaluate(_config(tmp_path, **after), report_only=report_only)
        assert (caught.value.field, caught.value.count) == (field, 2)
    assert len(runner) == 1  # nothing ran after the first call
    assert (tmp_path / "episodes.jsonl").read_text() == lines  # nothing written


def test_other_checkpoint_bytes_are_refused_and_the_same_bytes_elsewhere_resume(
    tmp_path: Path, runner: list[list[str]]
) -> None:
    jobs = plan_jobs(_config(tmp_path))
    _record(tmp_path, [_row(jobs[0], sha="0" * 64), _row(jobs[1])])
    message = _message(tmp_path, "checkpoint_sha256", "0" * 64, LIFT_SHA, "--checkpoints", count=1)
    with pytest.raises(ResumeMismatchError, match=re.escape(message)):
        evaluate(_config(tmp_path))
    folder = tmp_path / "elsewhere"
    folder.mkdir()
    (folder / "lift.safetensors").write_bytes((default_checkpoint_dir() / "lift.safetensors").read_bytes())
    _record(tmp_path, [_row(j) for j in jobs])  # recorded from the shipped folder
    assert evaluate(_config(tmp_path, checkpoints=str(folder))) == {"rows": 2}
    assert runner == [[]]  # the same bytes in another folder: the same episodes, nothing to run


def test_a_matching_resume_skips_and_runs_only_what_is_missing(
    tmp_path: Path, runner: list[list[str]]
) -> None:
    cal = {"policies": ["spr+cal", "baseline"], "monitor_configs": {"cal": CAL}, "steps_factor": 2}
    evaluate(_config(tmp_path, episodes=1, **cal))
    assert evaluate(_config(tmp_path, episodes=2, **cal)) == {"rows": 4}
    assert evaluate(_config(tmp_path, episodes=2, **cal), report_only=True) == {"rows": 4}
    assert runner == [
        ["lift|nominal|spr+cal|0000", "lift|nominal|baseline|0000"],
        ["lift|nominal|spr+cal|0001", "lift|nominal|baseline|0001"],
    ]


def test_the_preset_is_compared_only_where_it_sets_the_monitor(
    tmp_path: Path, runner: list[list[str]]
) -> None:
    policies = ["baseline", "spr+no-monitor", "spr+sprvla"]
    evaluate(_config(tmp_path, policies=policies))
    assert evaluate(_config(tmp_path, policies=policies, preset="sprvla")) == {"rows": 6}
    assert runner == [[f"lift|nominal|{p}|000{e}" for e in (0, 1) for p in policies], []]


OPTIONAL = ["seed", "image_size", "preset", "init_states", "render_samples", "monitor_config",
            "checkpoint_sha256"]  # fmt: skip


def test_rows_lacking_the_fields_still_resume(tmp_path: Path, runner: list[list[str]]) -> None:
    """A row from older code (or a crash) lacks fields: unknown, not a mismatch."""
    jobs = plan_jobs(_config(tmp_path))
    _record(tmp_path, [{k: v for k, v in _row(j).items() if k not in OPTIONAL} for j in jobs])
    other = _config(tmp_path, seed=7, image_size=64, preset="sprvla")
    assert evaluate(other) == {"rows": 2}
    assert evaluate(other, report_only=True) == {"rows": 2}
    assert runner == [[]]
    _record(tmp_path, [_row(j, sha=None) for j in jobs])  # a crash before the hash was known
    assert evaluate(_config(tmp_path)) == {"rows": 2}


def test_a_crashed_row_is_checked_unless_it_is_rerun(tmp_path: Path, runner: list[list[str]]) -> None:
    jobs = plan_jobs(_config(tmp_path, episodes=1))
    _record(tmp_path, [_row(jobs[0], status="crashed")])
    message = _message(tmp_path, "max_steps", 150, 300, "--max-steps/--steps-factor", count=1)
    with pytest.raises(ResumeMismatchError, match=re.escape(message)):
        evaluate(_config(tmp_path, episodes=1, steps_factor=2))
    evaluate(_config(tmp_path, episodes=1, steps_factor=2, retry_crashed=True))
    assert runner == [["lift|nominal|spr|0000"]]
    assert load_records(tmp_path)[0]["max_steps"] == 300  # the newest row wins


def test_the_cli_exits_2_with_the_message_and_dry_run_checks_too(
    tmp_path: Path, runner: list[list[str]], caplog: pytest.LogCaptureFixture,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    args = ["eval", "--tasks", "lift", "--episodes", "2", "--out", str(tmp_path), "--quiet"]
    evaluate(_config(tmp_path))
    message = _message(tmp_path, "max_steps", 150, 300, "--max-steps/--steps-factor")
    for extra in ([], ["--report-only"], ["--dry-run"]):
        caplog.clear()
        assert main([*args, "--steps-factor", "2", *extra]) == 2
        assert message in caplog.text
    capsys.readouterr()
    assert main([*args, "--dry-run"]) == 0
    assert capsys.readouterr().out == f"2 episodes in 1 cells\n2 already recorded in {tmp_path}\n"
    assert runner == [["lift|nominal|spr|0000", "lift|nominal|spr|0001"]]  # the first run only


def test_row_mismatch_reads_only_the_compared_fields() -> None:
    assert row_mismatch({"max_steps": 1, "log_dir": "a", "checkpoints": "x"}, {"max_steps": 1}) is None
    assert row_mismatch({"render_samples": None}, {"render_samples": 0}) == ("render_samples", None, 0)
    config = {"name": "cal", **CAL.model_dump(mode="json")}
    shorter = {k: v for k, v in config.items() if k != "rewind"}  # an older row: today's defaults fill it
    assert row_mismatch({"monitor_config": shorter}, {"monitor_config": config}) is None


def test_every_committed_results_folder_resumes_under_its_own_command(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture, capsys: pytest.CaptureFixture[str]
) -> None:
    """The command in each results.json, pointed at its folder, plans jobs its rows all match."""
    pytest.importorskip("libero")
    monkeypatch.chdir(ROOT)  # the commands name monitor config files relative to the repository
    folders = sorted(p.parent for p in (ROOT / "benchmarks" / "results").rglob("episodes.jsonl"))
    assert len(folders) >= 5
    for folder in folders:
        argv = shlex.split(json.loads((folder / "results.json").read_text())["command"])[1:]
        argv[argv.index("--out") + 1] = str(folder)  # some were written elsewhere, then moved
        assert main([*argv, "--dry-run"]) == 0, (folder, caplog.text)
        assert f"{len(load_records(folder))} already recorded in {folder}\n" in capsys.readouterr().out


def test_the_workers_own_record_resumes_its_job_and_no_other(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """The rows ``run_job`` writes (here one stopped before the simulator) carry what is compared."""
    from spr_reference.eval import episode as episode_module
    from spr_reference.eval import run_job

    def stop(*args: Any) -> None:
        raise RuntimeError("stopped before the simulator")

    monkeypatch.setattr(episode_module, "_env", stop)
    (job,) = plan_jobs(_config(tmp_path, episodes=1, policies=["spr+cal"], monitor_configs={"cal": CAL}))
    record = run_job(job)
    assert (record["status"], record["checkpoint_sha256"]) == ("crashed", LIFT_SHA)
    assert row_mismatch(record, planned_fields(job)) is None
    (longer,) = plan_jobs(
        _config(tmp_path, episodes=1, policies=["spr+cal"], monitor_configs={"cal": CAL_LONGER})
    )
    assert row_mismatch(record, planned_fields(longer)) == ("monitor_config.rewind.steps", 3, 5)
    (plain,) = plan_jobs(_config(tmp_path, episodes=1))
    assert run_job(plain)["monitor_config"] is None  # no named config, said so


COMPARED_VALUES = st.fixed_dictionaries(
    {"max_steps": st.integers(1, 2000), "image_size": st.integers(1, 512), "seed": st.integers(0, 2**31),
     "init_states": st.sampled_from(["fixed", "fresh"]), "render_samples": st.none() | st.integers(0, 16),
     "preset": st.sampled_from(["paper", "sprvla"]),
     "checkpoint_sha256": st.text("0123456789abcdef", min_size=64, max_size=64)}
)  # fmt: skip


@given(planned=COMPARED_VALUES, dropped=st.sets(st.sampled_from(list(COMPARED))), changed=st.sampled_from(
    ["max_steps", "image_size", "seed"]))  # fmt: skip
def test_a_row_matches_its_job_whatever_it_lacks_and_differs_where_it_differs(
    planned: dict[str, Any], dropped: set[str], changed: str
) -> None:
    row = {k: v for k, v in planned.items() if k not in dropped}
    assert row_mismatch(row, planned) is None
    assert row_mismatch(planned, {k: v for k, v in planned.items() if k not in dropped}) is None
    other = {**planned, changed: planned[changed] + 1}
    assert row_mismatch(other, planned) == (changed, planned[changed] + 1, planned[changed])
