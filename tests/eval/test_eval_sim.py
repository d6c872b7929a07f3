"""Closed-loop evaluation on lift: report files, replayable logs, resume, crashes, backends."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spr_reference.eval import EvalConfig, evaluate, load_records, plan_jobs, run_job, run_jobs
from spr_reference.model.checkpoint_files import file_sha256

pytestmark = pytest.mark.sim


def _config(out: Path, **kw: object) -> EvalConfig:
    base = dict(
        tasks=["lift"],
        suites=["nominal", "drop"],
        policies=["expert", "expert+no-monitor"],
        episodes=1,
        out=out,
        max_steps=60,
        image_size=64,
        backend="serial",
        progress=False,
    )
    base.update(kw)
    return EvalConfig(**base)


def test_eval_writes_the_report_and_replayable_logs_and_resumes(tmp_path: Path) -> None:
    from progress_monitor import iter_episodes

    paths = evaluate(_config(tmp_path))
    records = load_records(tmp_path)
    assert len(records) == 4 and all(r["status"] == "ok" for r in records)
    assert {p.name for p in paths.values()} == {
        "results.md",
        "results.csv",
        "results.json",
        "success_vs_length.png",
    }
    episodes = list(iter_episodes(sorted((tmp_path / "logs").glob("*.jsonl"))))
    assert len(episodes) == 4
    assert all(e.success is not None and len(e.queries) > 0 for e in episodes)
    # same seed, same initial state: the pair differs only by the monitor
    seeds = {(r["suite"], r["episode"]): set() for r in records}
    for r in records:
        seeds[(r["suite"], r["episode"])].add((r["seed"], r["init_state"]))
    assert all(len(v) == 1 for v in seeds.values())
    # resume: a second run with one more episode runs only the new ones
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    evaluate(_config(tmp_path, episodes=2))
    new = (tmp_path / "episodes.jsonl").read_text().splitlines()
    assert new[: len(lines)] == lines and len(new) == len(lines) + 4
    assert "| lift | drop | expert | " in paths["markdown"].read_text()


def test_a_torn_last_line_is_ignored_and_the_episode_rerun(tmp_path: Path) -> None:
    config = _config(tmp_path, suites=["nominal"], policies=["expert"])
    evaluate(config)
    sink = tmp_path / "episodes.jsonl"
    sink.write_text(sink.read_text() + '{"job_id": "lift|nominal|expert|0001", "sta')
    assert len(load_records(tmp_path)) == 1
    evaluate(_config(tmp_path, suites=["nominal"], policies=["expert"], episodes=2))
    assert len(load_records(tmp_path)) == 2


def test_a_crashed_episode_is_recorded_with_its_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import spr_reference.loop as loop

    def boom(*args: object, **kwargs: object) -> None:
        raise RuntimeError("simulated crash")

    monkeypatch.setattr(loop, "run_episode", boom)
    (job,) = plan_jobs(_config(tmp_path, suites=["nominal"], policies=["expert"]))
    record = run_job(job)
    assert record["status"] == "crashed"
    assert record["error"] == "RuntimeError: simulated crash"
    assert "Traceback" in record["traceback"]
    paths = evaluate(_config(tmp_path, suites=["nominal"], policies=["expert"]))
    assert json.loads(paths["json"].read_text())["crashed"][0]["error"] == "RuntimeError: simulated crash"
    monkeypatch.undo()
    evaluate(_config(tmp_path, suites=["nominal"], policies=["expert"]))  # crashed ones stay recorded
    assert load_records(tmp_path)[0]["status"] == "crashed"
    evaluate(_config(tmp_path, suites=["nominal"], policies=["expert"], retry_crashed=True))
    assert load_records(tmp_path)[0]["status"] == "ok"


def test_first_episode_shifts_the_initial_states_and_keeps_the_seeds(tmp_path: Path) -> None:
    late = plan_jobs(_config(tmp_path, suites=["nominal"], policies=["expert"], episodes=3, first_episode=48))
    full = plan_jobs(_config(tmp_path, suites=["nominal"], policies=["expert"], episodes=51))
    assert [j.episode for j in late] == [48, 49, 50]
    assert [(j.job_id, j.seed) for j in late] == [(j.job_id, j.seed) for j in full[48:]]
    with pytest.raises(ValueError, match="first_episode must be >= 0, actual value: -1"):
        plan_jobs(_config(tmp_path, first_episode=-1))


def test_process_pool_runs_episodes_in_spawned_workers(tmp_path: Path) -> None:
    jobs = plan_jobs(_config(tmp_path, suites=["nominal"], policies=["expert", "expert+no-monitor"]))
    records = list(run_jobs(jobs, backend="process", workers=2))
    assert sorted(r["job_id"] for r in records) == sorted(j.job_id for j in jobs)
    assert all(r["status"] == "ok" for r in records)


def test_ray_backend_in_local_mode(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    jobs = plan_jobs(_config(tmp_path, suites=["nominal"], policies=["expert"]))
    try:
        records = list(run_jobs(jobs, backend="ray", workers=1))
    finally:
        ray.shutdown()
    assert [r["status"] for r in records] == ["ok"]


def test_the_shipped_checkpoint_runs_with_the_monitor(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    from spr_reference.eval.policies import default_checkpoint_dir

    if not (default_checkpoint_dir() / "lift.safetensors").is_file():
        pytest.skip("no shipped lift checkpoint")
    (job,) = plan_jobs(_config(tmp_path, suites=["nominal"], policies=["spr"], max_steps=24))
    record = run_job(job)
    assert record["status"] == "ok", record.get("error")
    assert record["monitored"] and record["queries"] == 3
    assert record["checkpoint_sha256"] == file_sha256(default_checkpoint_dir() / "lift.safetensors")


def test_an_episode_does_not_depend_on_what_its_worker_ran_before(tmp_path: Path) -> None:
    """Recorded rows are re-run one by one: a worker's earlier episodes must not change the next."""
    pytest.importorskip("torch")
    config = _config(tmp_path, suites=["nominal", "drop"], policies=["spr", "spr+no-monitor"], max_steps=48)
    first, *others = plan_jobs(config)
    keys = ("success", "steps", "success_step", "rewinds", "queries", "anomalies")
    alone = run_job(first)
    for job in others:
        run_job(job)
    again = run_job(first)
    assert alone["status"] == again["status"] == "ok"
    assert {k: alone[k] for k in keys} == {k: again[k] for k in keys}


def test_a_libero_suite_name_means_all_its_tasks() -> None:
    from spr_reference.eval.suites import expand_tasks

    assert expand_tasks("lift,libero_object") == ["lift", *(f"libero_object/{i}" for i in range(10))]
    with pytest.raises(KeyError, match="unknown task or suite 'libero_nothing': use lift, stack") as info:
        expand_tasks("libero_nothing")
    assert len(str(info.value)) < 300  # the dozens of installed LIBERO-PRO suites are counted, not listed


def test_fresh_initial_states_are_seeded_and_marked(tmp_path: Path) -> None:
    config = _config(tmp_path, suites=["nominal"], policies=["expert"], episodes=2, init_states="fresh")
    jobs = plan_jobs(config)
    assert [j.job_id for j in jobs] == ["lift|nominal|expert|0000|fresh", "lift|nominal|expert|0001|fresh"]
    first, second = (run_job(j) for j in jobs)
    assert (first["init_state"], first["init_seed"], second["init_seed"]) == (-1, 100_000, 100_001)
    assert run_job(jobs[0])["steps"] == first["steps"]


def test_a_named_monitor_config_runs_and_is_recorded(tmp_path: Path) -> None:
    from progress_monitor import MonitorConfig

    stall = MonitorConfig(detectors=[{"type": "time_budget", "queries": 2}], rewind={"max_rewinds": 1})
    config = _config(
        tmp_path, suites=["nominal"], policies=["expert+budget"], monitor_configs={"budget": stall}
    )
    (job,) = plan_jobs(config)
    assert job.monitor_config == ("budget", stall.model_dump_json())
    record = run_job(job)
    assert record["status"] == "ok", record.get("error")
    assert record["rewinds"] == 1 and record["monitored"]
    assert record["fired"]["time_budget"] >= 1  # anomalies per detector
    assert record["resolved"] == "scripted expert, monitor (rewind), config budget"
    assert (
        MonitorConfig.model_validate({k: v for k, v in record["monitor_config"].items() if k != "name"})
        == stall
    )


def test_a_libero_pro_suite_uses_the_libero_model(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--suite libero-pro:lan`` runs ``libero_object_lan/i`` with the LIBERO-Object checkpoints."""
    import shutil

    from spr_reference.cli import main
    from spr_reference.eval import episode
    from spr_reference.eval.policies import default_checkpoint_dir

    shipped = default_checkpoint_dir() / "libero_object-baseline.safetensors"
    if not shipped.is_file():
        pytest.skip("no shipped LIBERO-Object baseline checkpoint")
    folder = tmp_path / "ckpt"
    folder.mkdir()
    shutil.copy(shipped, folder / shipped.name)  # the only file: nothing named after libero_object_lan
    args = ["eval", "--tasks", "libero_object/2", "--suite", "nominal,libero-pro:lan",
            "--policies", "baseline", "--episodes", "2", "--checkpoints", str(folder),
            "--out", str(tmp_path / "r")]  # fmt: skip
    assert main([*args, "--dry-run"]) == 0
    assert capsys.readouterr().out.startswith("4 episodes in 2 cells\n")
    jobs = plan_jobs(_config(tmp_path, tasks=["libero_object/2"], suites=["libero-pro:lan"],
                             policies=["baseline"], checkpoints=str(folder)))  # fmt: skip
    assert [(j.task, j.suite) for j in jobs] == [("libero_object/2", "libero-pro:lan")]

    def stop(*args: object) -> None:
        raise RuntimeError("stopped before the simulator")

    monkeypatch.setattr(episode, "_env", stop)
    record = run_job(jobs[0])  # the worker resolves the same checkpoint
    assert record["error"] == "RuntimeError: stopped before the simulator"
    assert record["resolved"] == "baseline checkpoint libero_object-baseline.safetensors, no monitor"
    assert record["model_key"] == str(folder / shipped.name)
