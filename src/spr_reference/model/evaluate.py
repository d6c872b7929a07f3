"""Closed-loop evaluation of a trained policy with the harness runner (needs the ``sim`` extra).

Example::

    python -m spr_reference.model.evaluate runs/lift/model.safetensors --task lift --states 40-49
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["evaluate_closed_loop", "main"]


def evaluate_closed_loop(
    checkpoint: str | Path,
    task: str,
    states: Sequence[int],
    *,
    monitor: bool = False,
    execute: int | None = None,
    max_steps: int | None = None,
    threads: int = 1,
) -> dict[str, Any]:
    """Success of ``checkpoint`` on initial states ``states`` of ``task``.

    Args:
        checkpoint: the model file.
        task: a harness task name (``lift``, ``stack``, ``libero_object/0``...).
        states: initial-state indexes.
        monitor: wrap the policy with :class:`progress_monitor.ProgressMonitor` (rewinds on anomalies).
        execute: actions of each chunk to execute before the next query (default: all).
        max_steps: step limit (default: the task's).
        threads: torch threads for the policy.

    Returns:
        A JSON-ready summary: per-state success, steps and rewinds, the success rate and timings.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    from spr_reference.model.policy import SPRPolicy
    from spr_reference.sim.env import EnvConfig, make_env
    from spr_reference.sim.runner import run_episode

    policy = SPRPolicy.from_checkpoint(checkpoint, threads=threads)
    env = make_env(task, EnvConfig(image_size=128))
    episodes = []
    t0 = time.perf_counter()
    for state in states:
        mon = None
        if monitor:
            from progress_monitor import ProgressMonitor

            mon = ProgressMonitor()
        result = run_episode(env, policy, mon, init_state=int(state), max_steps=max_steps, execute=execute)
        queries = max(1, len(result.queries))
        episodes.append({"state": int(state), "success": result.success, "steps": result.steps,
                         "rewinds": result.rewinds, "queries": len(result.queries),
                         "policy_ms_per_query": round(1e3 * result.policy_time / queries, 1)})  # fmt: skip
    env.close()
    wins = sum(e["success"] for e in episodes)
    return {"task": task, "checkpoint": str(checkpoint), "monitor": monitor, "episodes": episodes,
            "successes": wins, "n": len(episodes), "success_rate": wins / max(1, len(episodes)),
            "wall_s": round(time.perf_counter() - t0, 1)}  # fmt: skip


def _states(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        low, _, high = part.partition("-")
        out += list(range(int(low), int(high or low) + 1))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: print the summary as JSON (and append it to ``--out`` if given)."""
    p = argparse.ArgumentParser(description="closed-loop success of an SPR checkpoint")
    p.add_argument("checkpoint", type=Path)
    p.add_argument("--task", default="lift")
    p.add_argument("--states", default="0-9", help="e.g. 40-49 or 0,3,7")
    p.add_argument("--monitor", action="store_true")
    p.add_argument("--execute", type=int, default=None)
    p.add_argument("--max-steps", type=int, default=None)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    summary = evaluate_closed_loop(
        args.checkpoint,
        args.task,
        _states(args.states),
        monitor=args.monitor,
        execute=args.execute,
        max_steps=args.max_steps,
        threads=args.threads,
    )
    text = json.dumps(summary)
    print(text)
    if args.out is not None:
        with open(args.out, "a") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
