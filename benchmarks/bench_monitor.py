"""Per-query cost of ``ProgressMonitor.step`` on a parsed plan, against a bare baseline.

The baseline is the same rules written inline (a deque of counts, a deque of trajectories, the
comparisons), with no abstraction: the ratio is what the composable design costs.

Run:  python benchmarks/bench_monitor.py [--queries 20000] [--repeats 7] [--json out.json]

Prints the median microseconds per query by process CPU time and by wall clock, and the ratios.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import deque
from collections.abc import Callable

from progress_monitor import MonitorConfig, Plan, Point, ProgressMonitor, Subtask


def realistic_plans(n: int) -> list[Plan]:
    """A long episode: 3 subtasks, 5-point trajectories that move, counts that fall slowly."""
    subtasks = (
        Subtask("pick up the black bowl", Point(82, 146)),
        Subtask("place it on the plate", Point(178, 89)),
        Subtask("return the arm above the table", Point(128, 40)),
    )
    plans = []
    for i in range(n):
        count = 3 - (i // 200) % 3
        traj = tuple(Point((i + 7 * k) % 256, (3 * i + 11 * k) % 256) for k in range(5))
        plans.append(Plan(count=count, subtasks=subtasks[3 - count :], trajectory=traj))
    return plans


def bare_baseline(plans: list[Plan]) -> None:
    counts: deque[int] = deque(maxlen=4)
    trajs: deque[tuple[Point, ...]] = deque(maxlen=8)
    for plan in plans:
        c = plan.count
        if c is not None:
            counts.append(c)
            if len(counts) >= 3:
                h = counts
                _ = h[-2] >= h[-3] + 1 and h[-1] >= h[-3] + 1 and (len(h) < 4 or (h[-2] >= h[-4] + 1))
        t = plan.trajectory
        if t is not None:
            trajs.append(t)
            if len(trajs) == 8:
                _ = all(x == trajs[0] for x in trajs)


def monitored(plans: list[Plan]) -> None:
    monitor = ProgressMonitor(MonitorConfig.preset("paper"))
    monitor.reset("put the bowl on the plate")
    step = monitor.step
    for plan in plans:
        step(plan)


def per_query_us(
    cases: dict[str, Callable[[list[Plan]], None]], plans: list[Plan], repeats: int
) -> dict[str, dict[str, list[float]]]:
    """Microseconds per query of each case, by wall clock and by process CPU time.

    The cases take turns repeat by repeat, so that a change in machine load touches them alike;
    CPU time leaves out the time other jobs hold the core (this machine is shared).
    """
    times: dict[str, dict[str, list[float]]] = {name: {"wall": [], "cpu": []} for name in cases}
    for _ in range(repeats):
        for name, fn in cases.items():
            wall, cpu = time.perf_counter(), time.process_time()
            fn(plans)
            times[name]["cpu"].append((time.process_time() - cpu) / len(plans) * 1e6)
            times[name]["wall"].append((time.perf_counter() - wall) / len(plans) * 1e6)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    plans = realistic_plans(args.queries)
    times = per_query_us({"base": bare_baseline, "ours": monitored}, plans, args.repeats)
    out: dict[str, float] = {}
    for clock in ("cpu", "wall"):
        base, ours = times["base"][clock], times["ours"][clock]
        out[f"baseline_{clock}_us"] = statistics.median(base)
        out[f"monitor_{clock}_us"] = statistics.median(ours)
        # The median of the ratios within one repeat (both cases ran back to back).
        out[f"ratio_{clock}"] = statistics.median(o / b for o, b in zip(ours, base, strict=True))
    print("| what | median µs/query, CPU | ratio | median µs/query, wall | ratio |")
    print("|---|---:|---:|---:|---:|")
    base_cpu, base_wall = out["baseline_cpu_us"], out["baseline_wall_us"]
    print(f"| bare inline rules (baseline) | {base_cpu:.2f} | 1.0x | {base_wall:.2f} | 1.0x |")
    print(
        f"| ProgressMonitor.step(plan) | {out['monitor_cpu_us']:.2f} | {out['ratio_cpu']:.1f}x "
        f"| {out['monitor_wall_us']:.2f} | {out['ratio_wall']:.1f}x |"
    )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
