"""``spr eval --render-samples``: carried by the config, the jobs, the workers' envs and the records."""

from __future__ import annotations

import re
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pytest

from spr_reference.cli import main
from spr_reference.eval import EpisodeJob, EvalConfig, evaluate, load_records, plan_jobs, run_job
from spr_reference.eval import episode as episode_module
from spr_reference.eval import report as report_module
from spr_reference.eval import run as run_module

pytest.importorskip("robosuite")

BAD = "render_samples must be None or an integer in [0, 16], actual value: -1"


def _config(out: Path, **kw: Any) -> EvalConfig:
    base: dict[str, Any] = dict(
        tasks=["lift"], suites=["nominal"], policies=["expert"], episodes=2, out=out, progress=False
    )
    return EvalConfig(**{**base, **kw})


@pytest.mark.parametrize(
    ("samples", "ids"),
    [
        (None, ["lift|nominal|expert|0000", "lift|nominal|expert|0001"]),  # the ids rows always had
        (0, ["lift|nominal|expert|0000|samples0", "lift|nominal|expert|0001|samples0"]),
        (4, ["lift|nominal|expert|0000|samples4", "lift|nominal|expert|0001|samples4"]),
    ],
)
def test_jobs_carry_the_setting_and_a_set_one_has_its_own_ids(
    tmp_path: Path, samples: int | None, ids: list[str]
) -> None:
    jobs = plan_jobs(_config(tmp_path, render_samples=samples))
    assert [(j.job_id, j.render_samples) for j in jobs] == [(i, samples) for i in ids]


def test_a_bad_setting_stops_the_plan(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=re.escape(BAD)):
        plan_jobs(_config(tmp_path, render_samples=-1))


def test_the_cli_passes_it_on_and_rejects_a_bad_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    seen: list[EvalConfig] = []

    def fake_evaluate(config: EvalConfig, **kw: Any) -> dict[str, Path]:
        seen.append(config)
        markdown = tmp_path / "results.md"
        markdown.write_text("report\n")
        return {"markdown": markdown}

    monkeypatch.setattr(run_module, "evaluate", fake_evaluate)
    args = ["eval", "--tasks", "lift", "--policies", "expert", "--out", str(tmp_path / "r")]
    assert main([*args, "--render-samples", "0"]) == 0
    assert main(args) == 0
    assert [c.render_samples for c in seen] == [0, None]
    assert main([*args, "--render-samples", "-1", "--dry-run"]) == 2
    assert BAD in caplog.text


def test_the_record_and_the_workers_env_carry_it(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    asked: list[tuple[Any, ...]] = []

    def stop(*args: Any) -> None:
        asked.append(args)
        raise RuntimeError("stopped before the simulator")

    monkeypatch.setattr(episode_module, "_env", stop)
    (job, _) = plan_jobs(_config(tmp_path, render_samples=0))
    record = run_job(job)
    assert record["error"] == "RuntimeError: stopped before the simulator"
    assert (record["job_id"], record["render_samples"]) == ("lift|nominal|expert|0000|samples0", 0)
    assert asked == [("lift", 128, False, 0)]  # the env cache key holds the setting


def test_a_folder_resumed_with_another_setting_reruns_and_reports_only_that_setting(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ran: list[list[str]] = []
    reported: list[list[tuple[str, Any]]] = []

    def fake_run_jobs(jobs: list[EpisodeJob], **kw: Any) -> list[dict[str, Any]]:
        ran.append([j.job_id for j in jobs])
        return [
            {"job_id": j.job_id, **asdict(j), "status": "ok", "success": False, "steps": 9, "rewinds": 0}
            for j in jobs
        ]

    def fake_report(records: list[dict[str, Any]], out: Path, **kw: Any) -> dict[str, Path]:
        reported.append(sorted((r["job_id"], r.get("render_samples")) for r in records))
        return {}

    monkeypatch.setattr(run_module, "run_jobs", fake_run_jobs)
    monkeypatch.setattr(report_module, "write_report", fake_report)
    evaluate(_config(tmp_path))
    evaluate(_config(tmp_path, render_samples=0))  # nothing recorded with 0 yet: both run
    evaluate(_config(tmp_path, render_samples=0))  # resumed: nothing left to run
    evaluate(_config(tmp_path))
    plain = ["lift|nominal|expert|0000", "lift|nominal|expert|0001"]
    zero = [f"{i}|samples0" for i in plain]
    assert ran == [plain, zero, [], []]
    assert reported == [[(i, None) for i in plain], [(i, 0) for i in zero], [(i, 0) for i in zero],
                        [(i, None) for i in plain]]  # fmt: skip
    assert len(load_records(tmp_path)) == 4  # both settings stay recorded side by side


def _checkpoint_trained_with(samples: int | None, folder: Path) -> Path:
    """The shipped lift checkpoint with ``render_samples`` set in its stored model config."""
    import json

    from safetensors import safe_open
    from safetensors.numpy import save_file

    from spr_reference.eval.policies import default_checkpoint_dir

    source = default_checkpoint_dir() / "lift.safetensors"
    with safe_open(str(source), framework="numpy") as f:
        tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 (safe_open has no __iter__)
        meta = dict(f.metadata())
    meta["config"] = json.dumps({**json.loads(meta["config"]), "render_samples": samples})
    folder.mkdir(parents=True, exist_ok=True)
    save_file(tensors, str(folder / "lift.safetensors"), metadata=meta)
    return folder


@pytest.mark.parametrize(
    ("trained", "asked", "used"), [(0, None, 0), (0, 4, 4), (None, None, None), (None, 2, 2)]
)
def test_a_model_is_rendered_as_it_was_trained_unless_asked_otherwise(
    tmp_path: Path, trained: int | None, asked: int | None, used: int | None
) -> None:
    folder = _checkpoint_trained_with(trained, tmp_path / "ckpt")
    policies = ["spr+no-monitor", "expert"]
    jobs = plan_jobs(
        _config(tmp_path / "out", policies=policies, checkpoints=str(folder), render_samples=asked)
    )
    assert {(j.policy, j.render_samples) for j in jobs} == {("spr+no-monitor", used), ("expert", asked)}
