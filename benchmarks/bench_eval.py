"""Evaluation throughput: where an episode's time goes, episodes per hour, and 1 -> 2 workers.

Usage::

    MUJOCO_GL=egl PYTHONPATH=src python benchmarks/bench_eval.py breakdown \\
        --results benchmarks/results/libero_object_wrist_held --policy spr --jobs 10 \\
        [--against /tmp/main/src --rounds 2] [--json out.json]
    MUJOCO_GL=egl PYTHONPATH=src python benchmarks/bench_eval.py workers \\
        --results benchmarks/results/libero_object_wrist_held --policy spr --jobs 8

The jobs are recorded rows of a results folder (the first ``--jobs`` rows of ``--policy`` in the
order ``spr eval`` plans them: episode-major, every task's episode ``e`` before episode ``e + 1``),
re-run with the shipped checkpoints, so every run also checks that the outcomes (``success``,
``steps``, ``success_step``, ``rewinds``) are still the recorded ones.

``breakdown`` runs the jobs one after the other in a fresh process (what one ``spr eval`` worker
does) and splits each category's time *exclusively* (a frame rendered inside ``env.step`` counts
as rendering, not physics): env and policy builds (the worker's caches missing), resets, physics
(robosuite's ``step``), rendering (``SimEnv.render``), the observation's other work (poses,
projections), the policy call, the monitor, the log writer, and the rest of the job (runner,
broker, records). CPU time is process time, llvmpipe's threads included; with ``--against`` the
same jobs also run with another source tree (``git archive main src | tar -x -C /tmp/main``), the
two taking turns ``--rounds`` times (ABAB), and the ratios come from the same round.

``schedule`` simulates the scheduler (no simulator: ``--tasks`` x ``--episodes`` jobs of random
lengths on 2 workers) and counts the scene builds of the old plan-order dispatch and of
:func:`spr_reference.eval.backends._pick`, ``--rounds`` seeds.

``workers`` runs the same jobs through the process pool with 1 and then 2 workers (taking turns
``--rounds`` times) and reports the wall time and each worker's CPU time (from ``/proc``); the
CPU-time makespan (the busiest worker's CPU seconds) estimates the speed-up on two free cores when
other jobs load the machine.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

COMPARED = ("success", "steps", "success_step", "rewinds")
CATEGORIES = (
    "env_build",
    "policy_build",
    "reset",
    "physics",
    "render",
    "observation",
    "policy",
    "monitor",
    "logging",
    "job_other",
)


def _rows(results: Path, policy: str, jobs: int) -> list[dict[str, Any]]:
    from spr_reference.eval import load_records

    rows = [r for r in load_records(results) if r.get("status") == "ok" and r["policy"] == policy]
    rows.sort(key=lambda r: (r["episode"], r["task"], r["suite"]))
    return rows[:jobs]


def _job(row: dict[str, Any], log_dir: str) -> Any:
    from spr_reference.eval import EpisodeJob

    fields = {f.name for f in dataclasses.fields(EpisodeJob)}
    return EpisodeJob(**{**{k: row[k] for k in fields if k in row}, "checkpoints": None, "log_dir": log_dir})


class _Timers:
    """Exclusive time per category: a nested timed call's time is taken out of its caller's."""

    def __init__(self) -> None:
        self.wall = dict.fromkeys(CATEGORIES, 0.0)
        self.cpu = dict.fromkeys(CATEGORIES, 0.0)
        self.calls = dict.fromkeys(CATEGORIES, 0)
        self._stack: list[list[float]] = []  # per open call: [child wall, child cpu]

    def wrap(self, category: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            self._stack.append([0.0, 0.0])
            wall, cpu = time.perf_counter(), time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                dw, dc = time.perf_counter() - wall, time.process_time() - cpu
                child = self._stack.pop()
                self.wall[category] += dw - child[0]
                self.cpu[category] += dc - child[1]
                self.calls[category] += 1
                if self._stack:
                    self._stack[-1][0] += dw
                    self._stack[-1][1] += dc

        return timed


def _install(timers: _Timers) -> None:
    """Wrap the functions each category is made of (they exist in today's and earlier code)."""
    import robosuite.environments.base as rs_base

    import progress_monitor
    import spr_reference.eval.episode as episode
    import spr_reference.sim as sim
    from spr_reference.eval.policies import PolicySpec
    from spr_reference.model.policy import SPRPolicy
    from spr_reference.sim.env import SimEnv

    patches: list[tuple[Any, str, str]] = [
        (sim, "make_env", "env_build"),
        (PolicySpec, "build_policy", "policy_build"),
        (SimEnv, "reset", "reset"),
        (SimEnv, "sample_init_state", "reset"),
        (rs_base.MujocoEnv, "step", "physics"),
        (SimEnv, "render", "render"),
        (SimEnv, "observe", "observation"),
        (SPRPolicy, "__call__", "policy"),
        (progress_monitor.ProgressMonitor, "step", "monitor"),
        (episode, "write_episode_log", "logging"),
        (episode, "run_job", "job_other"),
    ]
    for owner, name, category in patches:
        setattr(owner, name, timers.wrap(category, getattr(owner, name)))


def child(results: Path, policy: str, jobs: int) -> dict[str, Any]:
    """Run the jobs one after the other (one worker's view) with the timers installed."""
    timers = _Timers()
    _install(timers)
    import spr_reference.eval.episode as episode

    rows = _rows(results, policy, jobs)
    differ = []
    steps = queries = 0
    wall, cpu = time.perf_counter(), time.process_time()
    with tempfile.TemporaryDirectory() as logs:
        for row in rows:
            record = episode.run_job(_job(row, logs))
            if record.get("status") != "ok":
                raise RuntimeError(f"{row['job_id']} crashed: {record.get('error')}")
            steps += record["steps"]
            queries += record["queries"]
            if any(record.get(k) != row.get(k) for k in COMPARED):
                differ.append(row["job_id"])
    total_wall, total_cpu = time.perf_counter() - wall, time.process_time() - cpu
    episode.close_envs()
    return {
        "jobs": len(rows),
        "steps": steps,
        "queries": queries,
        "outcomes_differ": differ,
        "wall_s": total_wall,
        "cpu_s": total_cpu,
        "wall_by_category_s": timers.wall,
        "cpu_by_category_s": timers.cpu,
        "calls": timers.calls,
    }


def _run_child(src: str, args: argparse.Namespace) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": src, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    command = [sys.executable, __file__, "child", "--results", str(args.results), "--policy", args.policy]
    out = subprocess.run(
        [*command, "--jobs", str(args.jobs)], env=env, stdout=subprocess.PIPE, text=True, check=True
    )
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def _summary(run: dict[str, Any]) -> dict[str, Any]:
    n = run["jobs"]
    return {
        "per_episode_cpu_s": {k: round(v / n, 3) for k, v in run["cpu_by_category_s"].items()},
        "per_episode_wall_s": {k: round(v / n, 3) for k, v in run["wall_by_category_s"].items()},
        "episode_cpu_s": round(run["cpu_s"] / n, 3),
        "episode_wall_s": round(run["wall_s"] / n, 3),
        "episodes_per_cpu_hour": round(3600 * n / run["cpu_s"], 1),
        "frames": run["calls"]["render"],
        "steps": run["steps"],
        "queries": run["queries"],
        "outcomes_differ": run["outcomes_differ"],
    }


def breakdown(args: argparse.Namespace) -> dict[str, Any]:
    here = str(Path(__file__).resolve().parents[1] / "src")
    trees = {"after": here} if not args.against else {"before": args.against, "after": here}
    runs: dict[str, list[dict[str, Any]]] = {k: [] for k in trees}
    for _ in range(args.rounds):
        for name, src in trees.items():
            runs[name].append(_run_child(src, args))
    out: dict[str, Any] = {name: [_summary(r) for r in rs] for name, rs in runs.items()}
    if args.against:
        out["speedup_cpu_per_round"] = [
            round(b["cpu_s"] / a["cpu_s"], 3) for b, a in zip(runs["before"], runs["after"], strict=True)
        ]
        out["speedup_wall_per_round"] = [
            round(b["wall_s"] / a["wall_s"], 3) for b, a in zip(runs["before"], runs["after"], strict=True)
        ]
    return out


def _proc_cpu(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _pool_run(rows: list[dict[str, Any]], workers: int) -> dict[str, Any]:
    """The jobs through the ``process`` backend's pool, with each worker's CPU time read at the end."""
    import concurrent.futures as futures_module

    from spr_reference.eval.backends import _process

    seen: dict[int, float] = {}
    original = futures_module.ProcessPoolExecutor.shutdown

    def shutdown(self: Any, *a: Any, **k: Any) -> Any:
        for pid in list(getattr(self, "_processes", {}) or {}):
            with contextlib.suppress(OSError):
                seen[pid] = _proc_cpu(pid)
        return original(self, *a, **k)

    futures_module.ProcessPoolExecutor.shutdown = shutdown  # type: ignore[method-assign]
    try:
        with tempfile.TemporaryDirectory() as logs:
            wall = time.perf_counter()
            records = list(_process([_job(r, logs) for r in rows], workers))
            wall = time.perf_counter() - wall
    finally:
        futures_module.ProcessPoolExecutor.shutdown = original  # type: ignore[method-assign]
    by_id = {r["job_id"]: r for r in records}
    differ = [r["job_id"] for r in rows if any(by_id[r["job_id"]].get(k) != r.get(k) for k in COMPARED)]
    return {
        "wall_s": round(wall, 2),
        "worker_cpu_s": sorted(round(v, 2) for v in seen.values()),
        "differ": differ,
    }


def workers(args: argparse.Namespace) -> dict[str, Any]:
    rows = _rows(args.results, args.policy, args.jobs)
    runs: dict[int, list[dict[str, Any]]] = {1: [], 2: []}
    for _ in range(args.rounds):
        for n in (1, 2):
            runs[n].append(_pool_run(rows, n))
    one, two = runs[1], runs[2]
    return {
        "jobs": len(rows),
        "runs": {str(k): v for k, v in runs.items()},
        "speedup_wall_per_round": [
            round(a["wall_s"] / b["wall_s"], 3) for a, b in zip(one, two, strict=True)
        ],
        "speedup_cpu_makespan_per_round": [
            round(max(a["worker_cpu_s"]) / max(b["worker_cpu_s"]), 3) for a, b in zip(one, two, strict=True)
        ],
    }


@dataclasses.dataclass(frozen=True)
class _Cell:
    task: str
    episode: int


def _simulate(jobs: list[_Cell], cost: dict[_Cell, float], workers: int, affinity: bool) -> dict[str, Any]:
    """Scene builds and makespan of one schedule: plan order (a shared queue, as the process pool
    was) or :func:`spr_reference.eval.backends._pick` (two jobs in flight per worker, as now)."""
    from collections import OrderedDict

    from spr_reference.eval.backends import _pick
    from spr_reference.eval.episode import _MAX_ENVS

    def remember(lru: OrderedDict[str, None], task: str) -> None:
        lru[task] = None
        lru.move_to_end(task)
        while len(lru) > _MAX_ENVS:
            lru.popitem(last=False)

    pending = list(jobs)
    pool = [
        {"recent": OrderedDict(), "cache": OrderedDict(), "queue": [], "free_at": 0.0} for _ in range(workers)
    ]
    builds, end = 0, 0.0

    def refill(worker: dict[str, Any]) -> None:
        while pending and len(worker["queue"]) < (2 if affinity else 1):
            job = pending.pop(_pick(pending, worker["recent"]) if affinity else 0)
            worker["queue"].append(job)
            remember(worker["recent"], job.task)

    for worker in pool:
        refill(worker)
    while any(w["queue"] for w in pool):
        worker = min((w for w in pool if w["queue"]), key=lambda w: w["free_at"])
        job = worker["queue"].pop(0)
        seconds = cost[job]
        if job.task not in worker["cache"]:
            builds += 1
            seconds += _BUILD_COST
        remember(worker["cache"], job.task)
        worker["free_at"] += seconds
        end = max(end, worker["free_at"])
        refill(worker)
    return {"builds": builds, "makespan": round(end, 1)}


_BUILD_COST = 2.5  # scene build, in the episode cost's units (LIBERO: 1.9-2.9 s against 5-15 s)


def schedule(args: argparse.Namespace) -> dict[str, Any]:
    """Scene builds per schedule for ``--tasks`` x ``--episodes`` jobs on 2 workers (simulated)."""
    import random

    out: dict[str, Any] = {}
    for seed in range(args.rounds):
        rng = random.Random(seed)
        jobs = [_Cell(f"t{t}", e) for e in range(args.episodes) for t in range(args.tasks)]
        cost = {j: rng.uniform(5, 15) for j in jobs}
        out[f"seed {seed}"] = {
            "plan order": _simulate(jobs, cost, 2, affinity=False),
            "affinity": _simulate(jobs, cost, 2, affinity=True),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("mode", choices=("breakdown", "workers", "schedule", "child"))
    parser.add_argument("--results", type=Path, default=Path("benchmarks/results/libero_object_wrist_held"))
    parser.add_argument("--policy", default="spr")
    parser.add_argument("--jobs", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--tasks", type=int, default=10, help="tasks (schedule)")
    parser.add_argument("--episodes", type=int, default=10, help="episodes per task (schedule)")
    parser.add_argument("--against", default=None, help="another src tree to compare with (breakdown)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    if args.mode == "child":
        sys.stdout.write(json.dumps(child(args.results, args.policy, args.jobs)) + "\n")
        return 0
    modes = {"breakdown": breakdown, "workers": workers, "schedule": schedule}
    result = modes[args.mode](args)
    text = json.dumps(result, indent=2)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as stream:
            stream.write(text + "\n")
    sys.stdout.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
