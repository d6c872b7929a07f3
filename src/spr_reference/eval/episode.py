"""One evaluation episode: the job description and the worker function that runs it.

A job is plain data (it crosses process and Ray boundaries). ``run_job`` builds (and caches, per
worker process) the environment and the policy, runs the episode with the harness runner,
writes the per-query log with :class:`progress_monitor.RolloutLogWriter` (readable by
``progress-monitor replay``) and returns a JSON-ready record. Any exception becomes a record
with ``status="crashed"`` and the error text: a crashed episode is never dropped.
"""

from __future__ import annotations

import json
import os
import re
import time
import traceback
import zlib
from collections import Counter, OrderedDict
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from spr_reference.model.checkpoint_files import checkpoint_model_config, file_sha256

if TYPE_CHECKING:
    from spr_reference.loop.runner import StepHook

__all__ = ["EpisodeJob", "episode_seed", "run_job", "write_episode_log"]

_ENVS: OrderedDict[tuple[str, int, bool, int | None], Any] = OrderedDict()
_MAX_ENVS = 3  # simulators kept per worker (a LIBERO scene holds a few hundred MB)
_POLICIES: dict[str, Any] = {}  # checkpoint policies by file: stateless, shared by every task


@dataclass(frozen=True)
class EpisodeJob:
    """Everything that fixes one episode.

    Attributes:
        task: the task name as given (``lift``, ``libero_object/3``).
        suite: the suite name (``nominal``, ``camera``, ``libero-pro:lan``...).
        policy: the policy name (``spr``, ``baseline+reverse-replay``...).
        episode: the episode index; the initial state is ``episode % number of initial states``.
        seed: the perturbation/fault seed (shared by every policy, so episodes pair up).
        max_steps: the step limit.
        image_size: the policy camera resolution.
        checkpoints: the checkpoint folder (``None``: shipped checkpoints).
        preset: the monitor preset.
        log_dir: where the per-episode JSONL log goes.
        init_states: ``fixed`` (the benchmark's initial state ``episode % 50``) or ``fresh`` (a
            state drawn by the task's sampler from seed ``FRESH_EVAL_SEED + episode``).
        monitor_config: ``(name, MonitorConfig JSON)`` of the named monitor config the policy name
            asks for (``spr+NAME``, from ``--monitor-config``), or ``None``.
        render_samples: the offscreen frames' multisamples (``EnvConfig.render_samples``;
            ``None``: the model's own, as every row recorded before the field existed).
    """

    task: str
    suite: str
    policy: str
    episode: int
    seed: int
    max_steps: int
    image_size: int
    checkpoints: str | None
    preset: str
    log_dir: str
    init_states: str = "fixed"
    monitor_config: tuple[str, str] | None = None
    render_samples: int | None = None

    @property
    def job_id(self) -> str:
        """A stable id, also the log's file name (the same as before for the default settings)."""
        fresh = "|fresh" if self.init_states == "fresh" else ""
        samples = "" if self.render_samples is None else f"|samples{self.render_samples}"
        return f"{self.task}|{self.suite}|{self.policy}|{self.episode:04d}{fresh}{samples}"

    @property
    def log_path(self) -> Path:
        """The episode's per-query JSONL log."""
        return Path(self.log_dir) / (re.sub(r"[^A-Za-z0-9_.-]+", "_", self.job_id) + ".jsonl")


def episode_seed(base: int, task: str, suite: str, episode: int) -> int:
    """The seed of an episode: a stable function of the run seed, task, suite and index (not the policy)."""
    return (zlib.crc32(f"{base}|{task}|{suite}".encode()) + 1_000_003 * episode) % (2**31)


def _env(task: str, image_size: int, wrist: bool = False, render_samples: int | None = None) -> Any:
    key = (task, image_size, wrist, render_samples)
    if key not in _ENVS:
        from spr_reference.sim import EnvConfig, make_env

        # make_env builds every model under a fixed seed, so all workers see the same scene.
        config = EnvConfig(image_size=image_size, wrist=wrist, render_samples=render_samples)
        _ENVS[key] = make_env(task, config)
        while len(_ENVS) > _MAX_ENVS:
            _, old_env = _ENVS.popitem(last=False)
            old_env.close()
    _ENVS.move_to_end(key)
    return _ENVS[key]


FRESH_EVAL_SEED: Final = 100_000
"""Fresh evaluation states use seeds from here on (``spr collect`` demos use seeds from 0)."""


def close_envs() -> None:
    """Close this process's cached simulators (each in its own GL context), e.g. before exit."""
    while _ENVS:
        _, env = _ENVS.popitem(last=False)
        env.close()
    _POLICIES.clear()


def _needs_wrist(model_key: str) -> bool:
    """Whether the policy's checkpoint (a file path key) reads the wrist camera."""
    if not model_key.endswith(".safetensors"):
        return False

    return bool(checkpoint_model_config(model_key).get("wrist", False))


def write_episode_log(
    path: str | Path,
    episode_id: str,
    instruction: str,
    result: Any,
    *,
    meta: dict[str, Any] | None = None,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write one episode's per-query log (``progress-monitor replay`` reads it) and return its path.

    Each query records the model's own text (``QueryTrace.text``: for the SPR model its decoded
    answer with ``<ACT_k>`` action tokens; ``None`` for a policy that answers with a plan) and the
    plan the monitor read (``QueryTrace.plan``, i.e. ``Decision.plan``), never a re-formatted text.

    Args:
        path: the JSONL file (written atomically by :class:`progress_monitor.RolloutLogWriter`).
        episode_id: the episode id in the log.
        instruction: the task instruction.
        result: the :class:`~spr_reference.loop.EpisodeResult`.
        meta: stored in the log header.
        extra: stored with the episode's outcome.
    """
    from progress_monitor import RolloutLogWriter

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with RolloutLogWriter(path, meta=meta or {}) as log:
        for i, q in enumerate(result.queries):
            log.write_query(
                episode_id,
                instruction,
                query=i,
                env_step=q.step,
                answer=q.text,
                plan=q.plan,
                decision=q.decision,
                instruction=q.instruction,
            )
        log.end_episode(
            episode_id, success=result.success, length=result.steps, task=instruction, **(extra or {})
        )
    return path


def run_job(job: EpisodeJob, *, hooks: Sequence[StepHook] = ()) -> dict[str, Any]:
    """Run one episode; never raises for an episode failure (returns a ``crashed`` record instead).

    ``hooks`` are extra runner hooks (see :func:`spr_reference.loop.run_episode`), called after
    the grasp tracker, e.g. to read the simulator during a re-run (``benchmarks/object_pose.py``);
    they must only read, so the episode stays the one recorded.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    fields = {k: v for k, v in asdict(job).items() if k != "monitor_config"}
    named_config = None  # recorded even for a crash, so a resume can compare it (None: no named config)
    if job.monitor_config is not None:
        named_config = {"name": job.monitor_config[0], **json.loads(job.monitor_config[1])}
    record: dict[str, Any] = {
        "job_id": job.job_id,
        **fields,
        "monitor_config": named_config,
        "status": "crashed",
        "error": None,
    }
    start = time.perf_counter()
    try:
        from progress_monitor import MonitorConfig
        from spr_reference.eval.failure_modes import GraspTracker, failure_mode
        from spr_reference.eval.policies import resolve_policy
        from spr_reference.eval.suites import suite_setup
        from spr_reference.loop import run_episode

        setup = suite_setup(job.suite, job.task, episode=job.episode, seed=job.seed)
        named = {}
        if job.monitor_config is not None:
            config_name, config_json = job.monitor_config
            named[config_name] = MonitorConfig.model_validate_json(config_json)
        # a task a suite renamed (libero_object_lan/3) is played by its original's checkpoint
        spec = resolve_policy(
            job.policy, setup.model_task, checkpoints=job.checkpoints, monitor_configs=named
        )
        record["resolved"] = spec.resolved
        record["model_key"] = spec.model_key
        record["monitored"] = spec.monitor_mode is not None
        # the exact checkpoint bytes, so a recorded row can be re-run and compared against them
        record["checkpoint_sha256"] = file_sha256(spec.model_key) if spec.checkpoint is not None else None
        env = _env(setup.task, job.image_size, _needs_wrist(spec.model_key), job.render_samples)
        env.set_perturbations(setup.perturbations)
        if spec.kind == "expert":  # an expert holds its env: built for each episode
            policy = spec.build_policy(env)
        else:
            if spec.model_key not in _POLICIES:
                _POLICIES[spec.model_key] = spec.build_policy(env)
            policy = spec.episode_policy(_POLICIES[spec.model_key], seed=job.seed, preset=job.preset, env=env)
        if job.init_states == "fresh":
            record["init_seed"] = FRESH_EVAL_SEED + job.episode
            init_state: Any = env.sample_init_state(record["init_seed"])
            record["init_state"] = -1
        elif job.init_states == "fixed":
            init_state = job.episode % env.num_init_states
            record["init_state"] = init_state
        else:
            raise ValueError(f"init_states must be 'fixed' or 'fresh', actual value: {job.init_states!r}")
        tracker = GraspTracker()  # reads the simulator only: the episode is the same with it
        result = run_episode(
            env,
            policy,
            spec.build_monitor(job.preset),
            max_steps=job.max_steps,
            init_state=init_state,
            render=spec.kind != "expert",
            faults=setup.faults,
            seed=job.seed,
            hooks=[tracker, *hooks],
        )
        grasp = tracker.trace()
        rewind_steps = [q.step for q in result.queries if getattr(q.decision, "rewind_started", False)]
        record.update(
            status="ok",
            success=result.success,
            steps=result.steps,
            success_step=result.success_step,
            rewinds=result.rewinds,
            anomalies=len(result.anomalies),
            fired=dict(Counter(getattr(a, "detector", str(a)) for _, _, a in result.anomalies)),
            rewind_steps=rewind_steps,
            recovered=bool(result.success and rewind_steps and result.success_step > rewind_steps[0]),
            faults=[list(f) for f in result.faults],
            queries=len(result.queries),
            policy_time=result.policy_time,
            grasp=grasp.to_dict(),
            failure_mode=failure_mode(grasp, success=result.success),
            instruction=env.instruction,
            log=str(job.log_path),
        )
        keys = ("suite", "policy", "rewinds", "success_step", "faults", "init_state", "seed")
        write_episode_log(
            job.log_path,
            job.job_id,
            env.instruction,
            result,
            meta={"job": asdict(job), "resolved": spec.resolved},
            extra={k: record[k] for k in keys},
        )
    except Exception as err:
        record.update(
            status="crashed", error=f"{type(err).__name__}: {err}", traceback=traceback.format_exc()
        )
    record["wall_time"] = time.perf_counter() - start
    return record
