"""Measure the scripted expert's success rate on the fixed initial states of each task.

Usage (the table in docs/expert_results.md was made this way)::

    PYTHONPATH=src python benchmarks/expert_success.py --states 50 --out expert_results.jsonl \\
        lift stack libero_object/0 ...        # default: every task in EXPERT_TASKS

Each finished task appends one JSON line (task, states, successes, mean steps, seconds), so an
interrupted run keeps what it measured. ``--markdown`` prints the table from a results file.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def _measure(task: str, states: int, chunk: int, max_steps: int | None) -> dict[str, object]:
    from spr_reference.expert.scripted import ExpertConfig, ScriptedExpert
    from spr_reference.loop.runner import run_episode
    from spr_reference.sim.env import make_env

    env = make_env(task)
    expert = ScriptedExpert(env, ExpertConfig(chunk_size=chunk))
    n = min(states, env.num_init_states)
    start = time.perf_counter()
    wins, steps, failed = 0, [], []
    for i in range(n):
        result = run_episode(env, expert, init_state=i, render=False, max_steps=max_steps)
        wins += result.success
        steps.append(result.steps)
        if not result.success:
            failed.append(i)
    env.close()
    return {
        "task": task,
        "states": n,
        "successes": wins,
        "rate": wins / n if n else 0.0,
        "mean_steps": sum(steps) / n if n else 0.0,
        "max_steps": max_steps or env.task.max_steps,
        "chunk_size": chunk,
        "failed_states": failed,
        "seconds": round(time.perf_counter() - start, 1),
    }


def _markdown(path: Path) -> str:
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    out = [
        "| task | states | successes | rate | mean steps | step limit | chunk | seconds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['task']} | {r['states']} | {r['successes']} | {100 * r['rate']:.0f}% | "
            f"{r['mean_steps']:.0f} | {r['max_steps']} | {r['chunk_size']} | {r['seconds']} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("tasks", nargs="*", help="task names (default: every EXPERT_TASKS entry)")
    parser.add_argument("--states", type=int, default=50)
    parser.add_argument("--chunk", type=int, default=1, help="expert chunk size (actions per query)")
    parser.add_argument("--max-steps", type=int, default=None, help="default: the task's usual limit")
    parser.add_argument("--out", type=Path, default=Path("expert_results.jsonl"))
    parser.add_argument("--markdown", action="store_true", help="print the table of --out and exit")
    args = parser.parse_args(argv)
    if args.markdown:
        sys.stdout.write(_markdown(args.out) + "\n")
        return 0
    from spr_reference.sim.tasks import EXPERT_TASKS

    for task in args.tasks or list(EXPERT_TASKS):
        row = _measure(task, args.states, args.chunk, args.max_steps)
        with args.out.open("a", encoding="utf-8") as stream:
            stream.write(json.dumps(row) + "\n")
        sys.stdout.write(json.dumps(row) + "\n")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
