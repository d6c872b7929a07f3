"""Time parse_plan and format_plan on a realistic SPR answer, against a naive regex-only parser.

The answer has 100 depth tokens, 3 described subtasks, a 5-point trajectory and an 8 x 7 numeric
action chunk (about 2,000 characters). The naive baseline does what the public SPR parser does:
one regex for the count, the goal list cut at the first period, ``json.loads`` for the lists,
and no validation.

Usage::

    python benchmarks/bench_parse.py [--batches 300] [--calls 50] [--json results.json]

Prints a markdown table of the median (and 10th/90th percentile) microseconds per call.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from progress_monitor.formatter import format_plan
from progress_monitor.parser import parse_plan
from progress_monitor.plan import Plan, Point, Subtask

_NAIVE_COUNT = re.compile(r"The number of subtasks is (\d+)")
_NAIVE_GOALS = re.compile(r"The subtask goals are: ([^.]*)\.")
_NAIVE_POINT = re.compile(r"\[(\d+), (\d+)\]")
_NAIVE_TRAJECTORY = re.compile(r"The trajectory of the end effector in the first image is (\[\[.*?\]\])")
_NAIVE_DEPTH = re.compile(r"<DEPTH_(\d+)>")
_NAIVE_ACTIONS = re.compile(r"the action that the robot should take is (\[\[.*?\]\])")


def realistic_plan() -> Plan:
    """A plan shaped like a LIBERO answer: fixed values, so every run times the same text."""
    depth = tuple((7 * i + 3 * (i // 10)) % 128 for i in range(100))
    subtasks = (
        Subtask("pick up the black bowl between the plate and the ramekin", Point(82, 146)),
        Subtask("place it on the plate", Point(178, 89)),
        Subtask("open the top drawer of the cabinet", Point(41, 203)),
    )
    trajectory = (Point(128, 68), Point(113, 85), Point(101, 102), Point(92, 120), Point(82, 146))
    actions = tuple(
        (*(round((r * 7 + c) * 0.0371 % 2 - 1, 4) for c in range(6)), 1.0 if r < 4 else -1.0)
        for r in range(8)
    )
    return Plan(count=3, subtasks=subtasks, trajectory=trajectory, depth=depth, actions=actions)


def naive_parse(text: str) -> dict[str, Any]:
    """The public parser's approach: fast, unvalidated, and blind to periods in descriptions."""
    out: dict[str, Any] = {}
    if (count := _NAIVE_COUNT.search(text)) is not None:
        out["count"] = int(count.group(1))
    if (goals := _NAIVE_GOALS.search(text)) is not None:
        out["subtask_points"] = [[int(x), int(y)] for x, y in _NAIVE_POINT.findall(goals.group(1))]
    if (trajectory := _NAIVE_TRAJECTORY.search(text)) is not None:
        out["trajectory"] = json.loads(trajectory.group(1))
    start, end = text.find("<DEPTH_START>"), text.find("<DEPTH_END>")
    if 0 <= start < end:
        out["depth"] = [int(k) for k in _NAIVE_DEPTH.findall(text, start, end)]
    if (actions := _NAIVE_ACTIONS.search(text)) is not None:
        out["actions"] = json.loads(actions.group(1))
    return out


def time_per_call(function: Callable[[], object], batches: int, calls: int) -> list[float]:
    """Microseconds per call, one figure per batch of ``calls`` calls."""
    for _ in range(calls):  # warm up caches and the regex engine
        function()
    figures = []
    for _ in range(batches):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        figures.append((time.perf_counter() - start) / calls * 1e6)
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, default=300, help="timed batches (default 300)")
    parser.add_argument("--calls", type=int, default=50, help="calls per batch (default 50)")
    parser.add_argument("--json", type=Path, metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args(argv)

    plan = realistic_plan()
    text = format_plan(plan)
    if parse_plan(text) != plan:
        raise SystemExit("parse_plan(format_plan(plan)) != plan: the benchmark would time a bug")
    naive = naive_parse(text)
    if naive["count"] != plan.count or len(naive["subtask_points"]) != len(plan.subtasks or ()):
        raise SystemExit("the naive baseline did not read the answer")

    cases: dict[str, Callable[[], object]] = {
        "parse_plan (strict)": lambda: parse_plan(text),
        "parse_plan (lenient)": lambda: parse_plan(text, strict=False),
        "format_plan": lambda: format_plan(plan),
        "naive regex + json baseline": lambda: naive_parse(text),
        "Plan(...) construction alone": lambda: Plan(
            count=plan.count,
            subtasks=plan.subtasks,
            trajectory=plan.trajectory,
            depth=plan.depth,
            actions=plan.actions,
        ),
    }
    results: dict[str, dict[str, float]] = {}
    for name, function in cases.items():
        figures = sorted(time_per_call(function, args.batches, args.calls))
        deciles = statistics.quantiles(figures, n=10)
        results[name] = {
            "median_us": statistics.median(figures),
            "p10_us": deciles[0],
            "p90_us": deciles[-1],
        }

    print(
        f"Answer: {len(text)} characters; {args.batches} batches x {args.calls} calls; "
        f"Python {platform.python_version()} on {platform.machine()}\n"
    )
    print("| case | median µs/call | p10 | p90 |")
    print("|---|---:|---:|---:|")
    for name, r in results.items():
        print(f"| {name} | {r['median_us']:.1f} | {r['p10_us']:.1f} | {r['p90_us']:.1f} |")
    ratio = results["parse_plan (strict)"]["median_us"] / results["naive regex + json baseline"]["median_us"]
    print(f"\nparse_plan / naive baseline: {ratio:.2f}x")

    if args.json is not None:
        payload = {
            "text_chars": len(text),
            "batches": args.batches,
            "calls_per_batch": args.calls,
            "python": platform.python_version(),
            "machine": platform.machine(),
            "results": results,
        }
        args.json.write_text(json.dumps(payload, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
