"""Simulation speed: steps/s with and without the camera, and the runner's overhead.

Usage::

    PYTHONPATH=src python benchmarks/bench_sim.py --steps 300 --repeats 3 [--json out.json] [TASK ...]

For each task (default: ``lift`` and ``libero_object/0``) it measures, in the same process and
interleaved, the best of ``--repeats`` runs of ``--steps`` control steps with zero actions, in
wall-clock and in process CPU time (CPU time is robust to other processes' load; llvmpipe's render
threads count in it too):

- ``raw``: robosuite's own ``env.step`` (no observation of ours, no rendering);
- ``harness``: ``SimEnv.step`` (our observation: poses, projection), no rendering;
- ``camera``: ``SimEnv.step(render=True)`` (one policy image per step at ``--size`` px);
- ``runner``: ``run_episode`` with a trivial policy (8-action chunks, no monitor, no rendering);
  its overhead is ``(runner - raw) / raw`` (the trivial policy costs nothing measurable);
- ``runner_query_render``: the same with the policy image rendered on query steps only.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import numpy as np


def _clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _since(t0: tuple[float, float]) -> tuple[float, float]:
    wall, cpu = _clock()
    return wall - t0[0], cpu - t0[1]


def measure(task: str, steps: int, repeats: int, size: int) -> dict[str, Any]:
    """Best-of-``repeats`` wall and CPU seconds of each variant on one task."""
    from spr_reference.loop.runner import run_episode
    from spr_reference.sim.env import EnvConfig, make_env

    env = make_env(task, EnvConfig(image_size=size))
    action = np.zeros(7)
    action[-1] = -1.0
    chunk = np.tile(action, (8, 1))

    def raw() -> tuple[float, float]:
        env.reset(0, render=False)
        t0 = _clock()
        for _ in range(steps):
            env.raw_env.step(action)
        return _since(t0)

    def harness(render: bool) -> tuple[float, float]:
        env.reset(0, render=False)
        t0 = _clock()
        for _ in range(steps):
            env.step(action, render=render)
        return _since(t0)

    def runner(render: bool) -> tuple[float, float]:
        # The runner resets the env itself; time a reset alone and subtract it.
        t0 = _clock()
        env.reset(0, render=render)
        reset = _since(t0)
        t0 = _clock()
        run_episode(
            env,
            lambda obs, instr: ("", chunk),
            init_state=0,
            render=render,
            max_steps=steps,
            stop_on_success=False,
        )
        total = _since(t0)
        return total[0] - reset[0], total[1] - reset[1]

    variants = {
        "raw": raw,
        "harness": lambda: harness(False),
        "camera": lambda: harness(True),
        "runner": lambda: runner(False),
        "runner_query_render": lambda: runner(True),
    }
    times: dict[str, list[tuple[float, float]]] = {k: [] for k in variants}
    for _ in range(repeats):  # interleaved, so load changes hit every variant alike
        for name, fn in variants.items():
            times[name].append(fn())
    wall = {k: min(t[0] for t in v) for k, v in times.items()}
    cpu = {k: min(t[1] for t in v) for k, v in times.items()}
    env.close()
    return {
        "task": task,
        "steps": steps,
        "image_size": size,
        "steps_per_s_wall": {k: round(steps / v, 1) for k, v in wall.items()},
        "steps_per_s_cpu": {k: round(steps / v, 1) for k, v in cpu.items()},
        "runner_overhead_vs_raw_cpu": round((cpu["runner"] - cpu["raw"]) / cpu["raw"], 4),
        "harness_overhead_vs_raw_cpu": round((cpu["harness"] - cpu["raw"]) / cpu["raw"], 4),
        "runner_overhead_vs_raw_wall": round((wall["runner"] - wall["raw"]) / wall["raw"], 4),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("tasks", nargs="*", default=["lift", "libero_object/0"])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    rows = [measure(t, args.steps, args.repeats, args.size) for t in args.tasks]
    text = json.dumps(rows, indent=2)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as stream:
            stream.write(text + "\n")
    sys.stdout.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
