"""``evaluate``: plan every (task, suite, policy, episode) job, run what is missing, write the report.

Results go to ``<out>/episodes.jsonl``, one line per finished episode, appended and flushed as
each finishes; a rerun with the same ``out`` skips every job already recorded there (resume),
after checking that each such row is the episode planned (same step limit, seed, image size,
preset, named config and checkpoint bytes; :mod:`spr_reference.eval.resume`).
Crashed episodes are recorded too (``status="crashed"`` with the error); ``retry_crashed=True``
runs them again (the newest record of a job wins).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from progress_monitor import MonitorConfig
from progress_monitor.atomic import remove_stale_temps
from spr_reference.eval.backends import run_jobs
from spr_reference.eval.episode import EpisodeJob, episode_seed
from spr_reference.eval.policies import PolicySpec, PolicyUnavailableError, resolve_policy
from spr_reference.eval.resume import resumable_records
from spr_reference.eval.suites import SuiteNotApplicable, expand_tasks, suite_setup, validate_suite

__all__ = ["EvalConfig", "evaluate", "load_records", "plan_jobs", "record_problem"]

_log = logging.getLogger("spr.eval")


@dataclass
class EvalConfig:
    """What to evaluate.

    Attributes:
        tasks: task names; a LIBERO suite name means all its tasks.
        suites: suite names (see :mod:`spr_reference.eval.suites`).
        policies: policy names (see :mod:`spr_reference.eval.policies`).
        episodes: episodes per (task, suite, policy); episode ``i`` uses initial state ``i mod 50``.
        first_episode: index of the first episode (``40`` with ``episodes=10``: initial states
            40-49, e.g. the states a model was not trained on); seeds follow the index.
        out: the output folder.
        seed: the run seed (perturbation and fault seeds derive from it).
        max_steps: the step limit (``None``: the task's usual limit times ``steps_factor``).
        steps_factor: multiplies the task's limit when ``max_steps`` is ``None`` (SPR used 2).
        image_size: the policy camera resolution.
        checkpoints: the checkpoint folder (``None``: the shipped ones).
        preset: the monitor preset.
        init_states: ``fixed`` (the benchmark's 50 initial states) or ``fresh`` (states drawn by
            the task's own sampler from seeds disjoint from every demo's: for calibration runs).
        preset: the monitor preset of monitored policies that name no config.
        monitor_configs: named monitor configs, which policy names use as modifiers
            (``spr+NAME``; see :mod:`spr_reference.eval.policies`).
        render_samples: multisamples of the offscreen frames (``EnvConfig.render_samples``;
            ``None``: the model's own). Another value changes the pixels; its jobs have their own
            ids (``...|samples0``), so a folder resumed with another value reruns every episode
            and reports only those of the value asked for.
        backend: ``process``, ``serial`` or ``ray``; ``workers``: parallel workers.
        skip_unavailable: record unavailable (policy, task) cells as skipped instead of failing.
        retry_crashed: rerun episodes recorded as crashed.
    """

    tasks: Sequence[str]
    suites: Sequence[str] = ("nominal",)
    policies: Sequence[str] = ("spr",)
    episodes: int = 50
    first_episode: int = 0
    out: Path = Path("results")
    seed: int = 0
    max_steps: int | None = None
    steps_factor: float = 1.0
    image_size: int = 128
    checkpoints: str | None = None
    preset: str = "paper"
    init_states: str = "fixed"
    monitor_configs: Mapping[str, MonitorConfig] = field(default_factory=dict)
    render_samples: int | None = None
    backend: str = "process"
    workers: int = 2
    ray_address: str | None = None
    skip_unavailable: bool = False
    retry_crashed: bool = False
    progress: bool = True
    skipped: list[str] = field(default_factory=list)


_RECORD_FIELDS: Final = {
    "job_id": str,
    "task": str,
    "suite": str,
    "policy": str,
    "episode": int,
    "status": str,
}
_OK_FIELDS: Final = {"success": bool, "steps": int, "max_steps": int, "rewinds": int}


def record_problem(record: Any) -> str | None:
    """Why ``record`` is not a full episode record (the report reads these fields), else ``None``.

    Example:
        >>> record_problem({"job_id": "x"})
        "missing or mistyped field 'task'"
    """
    if not isinstance(record, dict):
        return f"not a JSON object: {type(record).__name__}"
    ok = record.get("status") == "ok"
    for name, kind in (*_RECORD_FIELDS.items(), *(_OK_FIELDS.items() if ok else ())):
        value = record.get(name)
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            return f"missing or mistyped field {name!r}"
    step = record.get("success_step")
    if ok and record["success"] and (not isinstance(step, int) or isinstance(step, bool)):
        return "missing or mistyped field 'success_step'"
    return None


def load_records(out: str | Path) -> list[dict[str, Any]]:
    """The newest record of each job in ``<out>/episodes.jsonl``.

    A line that is not a full record (a torn write, a hand edit) is skipped with a warning naming
    it; its job counts as not run, so a resumed evaluation runs it again.
    """
    path = Path(out) / "episodes.jsonl"
    records: dict[str, dict[str, Any]] = {}
    if not path.is_file():
        return []
    with open(path, "rb") as fh:
        for number, raw in enumerate(fh, 1):
            if not raw.strip():
                continue
            try:
                record = json.loads(raw.decode("utf-8"))
            except (ValueError, RecursionError) as err:  # bad UTF-8, bad JSON, too deep or long
                problem: str | None = f"not valid JSON ({type(err).__name__})"
            else:
                problem = record_problem(record)
            if problem is not None:
                _log.warning("%s:%d: skipped: %s", path, number, problem)
                continue
            records[record["job_id"]] = record
    return list(records.values())


def _drop_torn_tail(path: Path) -> None:
    """Cut a last line left half-written by an interrupted run, so appends start on a fresh line."""
    if not path.is_file():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def plan_jobs(config: EvalConfig) -> list[EpisodeJob]:
    """Every job of the run, in a fixed order (episode 0 of every cell, then episode 1...).

    Raises:
        PolicyUnavailableError: a policy cannot be built for a task (unless ``skip_unavailable``).
        ValueError: an unknown suite, a bad episode range or ``render_samples``.
    """
    from spr_reference.sim import get_task
    from spr_reference.sim.observation import check_render_samples

    check_render_samples(config.render_samples)
    if config.episodes < 1:
        raise ValueError(f"episodes must be >= 1, actual value: {config.episodes}")
    if config.first_episode < 0:
        raise ValueError(f"first_episode must be >= 0, actual value: {config.first_episode}")
    for suite in config.suites:
        validate_suite(suite)
    jobs = []
    unavailable: set[tuple[str, str]] = set()
    for task in expand_tasks(list(config.tasks)):
        for suite in config.suites:
            try:
                setup = suite_setup(suite, task, episode=0, seed=0)
                setup_task, model_task = setup.task, setup.model_task
                spec = get_task(setup_task)
            except (SuiteNotApplicable, KeyError) as err:
                config.skipped.append(f"{task} x {suite}: {err}")
                continue
            limit = config.max_steps or round(spec.max_steps * config.steps_factor)
            for policy in config.policies:
                try:
                    spec = resolve_policy(  # a renamed task is served by its original's model
                        policy,
                        model_task,
                        checkpoints=config.checkpoints,
                        monitor_configs=config.monitor_configs,
                    )
                except PolicyUnavailableError as err:
                    if not config.skip_unavailable:
                        raise
                    if (policy, model_task) not in unavailable:
                        unavailable.add((policy, model_task))
                        config.skipped.append(f"{model_task} x {policy} (every suite): {err}")
                    continue
                for episode in range(config.first_episode, config.first_episode + config.episodes):
                    jobs.append(
                        EpisodeJob(
                            task=task,
                            suite=suite,
                            policy=policy,
                            episode=episode,
                            seed=episode_seed(config.seed, task, suite, episode),
                            max_steps=limit,
                            image_size=config.image_size,
                            checkpoints=config.checkpoints,
                            preset=config.preset,
                            log_dir=str(Path(config.out) / "logs"),
                            init_states=config.init_states,
                            monitor_config=_named_config(spec.monitor, config.monitor_configs),
                            render_samples=_render_samples(config.render_samples, spec),
                        )
                    )
    # episode-major order: an interrupted run leaves every cell with the same first episodes
    jobs.sort(key=lambda j: j.episode)
    return jobs


def _render_samples(asked: int | None, spec: PolicySpec) -> int | None:
    """The frames' multisamples of a policy's episodes: ``asked`` (``--render-samples``) if given,
    else those its checkpoint was trained on (``ModelConfig.render_samples``; ``None``: the scene's own).
    """
    if asked is not None or spec.checkpoint is None:
        return asked
    from spr_reference.model.checkpoint_files import checkpoint_model_config

    trained = checkpoint_model_config(spec.checkpoint).get("render_samples")
    return None if trained is None else int(trained)


def _named_config(name: str | None, configs: Mapping[str, MonitorConfig]) -> tuple[str, str] | None:
    """What a job carries of the named config its policy uses (presets travel by name)."""
    if name is None or name not in configs:
        return None
    return name, configs[name].model_dump_json()


def evaluate(config: EvalConfig, *, command: str | None = None, report_only: bool = False) -> dict[str, Path]:
    """Run the evaluation (resuming) and write the report; returns the report's paths.

    Args:
        config: what to run.
        command: the command line, written into the report.
        report_only: run nothing; write the report from the episodes already recorded in ``out``.

    Raises:
        ResumeMismatchError: a row of ``out`` that a planned job would skip (or, with
            ``report_only``, report) was recorded with other settings (a ``ValueError``).
    """
    from tqdm import tqdm

    from spr_reference.eval.report import write_report

    out = Path(config.out)
    jobs = plan_jobs(config)  # bad tasks, suites or policies stop here, before the folder exists
    # rows recorded with another step limit, seed, config... stop here, before anything runs
    recorded = resumable_records(
        jobs, load_records(out), out, retry_crashed=config.retry_crashed, report_only=report_only
    )
    out.mkdir(parents=True, exist_ok=True)
    if report_only:
        return write_report(recorded, out, command=command, not_run=config.skipped)
    wanted = {j.job_id for j in jobs}
    for stale in (*remove_stale_temps(out), *remove_stale_temps(out / "logs")):
        _log.info("removed %s (left by an interrupted run)", stale)
    done = {r["job_id"] for r in recorded}
    todo = [j for j in jobs if j.job_id not in done]
    _log.info(
        "%d jobs planned, %d already recorded in %s, %d to run",
        len(jobs),
        len(jobs) - len(todo),
        out,
        len(todo),
    )
    for line in config.skipped:
        _log.warning("skipped %s", line)
    bar = tqdm(total=len(todo), desc="eval", unit="ep", disable=not config.progress)
    wins = crashed = 0
    _drop_torn_tail(out / "episodes.jsonl")
    with open(out / "episodes.jsonl", "a", encoding="utf-8") as sink:
        for record in run_jobs(
            todo, backend=config.backend, workers=config.workers, ray_address=config.ray_address
        ):
            sink.write(json.dumps(record, default=str) + "\n")
            sink.flush()
            wins += bool(record.get("success"))
            crashed += record.get("status") != "ok"
            bar.update(1)
            bar.set_postfix(success=wins, crashed=crashed)
    bar.close()
    records = [r for r in load_records(out) if r["job_id"] in wanted]
    return write_report(records, out, command=command, not_run=config.skipped)
