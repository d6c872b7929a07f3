"""Per-query cost of ``ProgressMonitor.step`` on a parsed plan, against a bare baseline.

The baseline is the same rules written inline (a deque of counts, a deque of trajectories, the
comparisons), with no abstraction: the ratio is what the composable design costs.

Run:  python benchmarks/bench_monitor.py [--queries 20000] [--repeats 7] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import deque

from progress_monitor import Plan, Point, ProgressMonitor, Subtask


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
    monitor = ProgressMonitor.from_preset("paper")
    monitor.reset("put the bowl on the plate")
    step = monitor.step
    for plan in plans:
        step(plan)


def per_query_us(fn, plans: list[Plan], repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn(plans)
        times.append((time.perf_counter() - start) / len(plans) * 1e6)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    plans = realistic_plans(args.queries)
    base = statistics.median(per_query_us(bare_baseline, plans, args.repeats))
    ours = statistics.median(per_query_us(monitored, plans, args.repeats))
    rows = [("bare inline rules (baseline)", base, 1.0), ("ProgressMonitor.step(plan)", ours, ours / base)]
    print("| what | median µs/query | ratio to baseline |")
    print("|---|---|---|")
    for name, us, ratio in rows:
        print(f"| {name} | {us:.2f} | {ratio:.1f}x |")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"baseline_us": base, "monitor_us": ours, "ratio": ours / base}, f, indent=2)


if __name__ == "__main__":
    main()
