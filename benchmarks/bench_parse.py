"""Time parse_plan and format_plan on a realistic SPR answer, against two baselines.

The answer has 100 depth tokens, 3 described subtasks, a 5-point trajectory and an 8 x 7 numeric
action chunk (about 2,000 characters). Both baselines read the same fields and validate nothing:

- *naive*: one regex per field, the goal list cut at the first period, ``json.loads`` for the lists;
- *SPRVLA style*: the public SPR code's way (``experiments/libero/sprvla.py`` of TingjunDai/SPRVLA):
  a lazy ``.*?`` regex per field, the goal paragraph split by a ``description at [x, y]`` regex
  with a leading ``and``/``,`` stripped, each point list split on commas with a number regex per
  coordinate, and the action list read with ``ast.literal_eval`` (as its evaluation loop does for
  action strings).

Usage::

    python benchmarks/bench_parse.py [--batches 300] [--calls 50] [--json results.json]

Prints a markdown table of the median (and 10th/90th percentile) microseconds per call, then the
ratios: each the median over batches of the ratio within one round (the cases take turns).
"""

from __future__ import annotations

import argparse
import ast
import json
import platform
import re
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from progress_monitor import Plan, Point, Subtask, format_plan, parse_plan

_NAIVE_COUNT = re.compile(r"The number of subtasks is (\d+)")
_NAIVE_GOALS = re.compile(r"The subtask goals are: ([^.]*)\.")
_NAIVE_POINT = re.compile(r"\[(\d+), (\d+)\]")
_NAIVE_TRAJECTORY = re.compile(r"The trajectory of the end effector in the first image is (\[\[.*?\]\])")
_NAIVE_DEPTH = re.compile(r"<DEPTH_(\d+)>")
_NAIVE_ACTIONS = re.compile(r"the action that the robot should take is (\[\[.*?\]\])")

_LIST = r"(\[(?:[^\[\]]|\[[^\[\]]*\])+\])"  # a list of flat lists, one level deep
_SPR_DEPTH = re.compile(r"<DEPTH_START>(.*?)<DEPTH_END>", re.DOTALL)
_SPR_COUNT = re.compile(r"The number of subtasks is (\d+)", re.IGNORECASE)
_SPR_GOALS = re.compile(r"The subtask goals are:\s*(.+?)(?:\.|$)", re.IGNORECASE | re.DOTALL)
_SPR_GOAL = re.compile(r"([^,\[\]]+?)\s+at\s+\[([^\[\]]+)\]")
_SPR_LEADING = re.compile(r"^(and\s+|,\s*)", re.IGNORECASE)
_SPR_TRAJECTORY = re.compile(r"The trajectory of the end effector.*?is\s*" + _LIST, re.IGNORECASE | re.DOTALL)
_SPR_ACTIONS = re.compile(r"the action that the robot should take is\s*" + _LIST, re.IGNORECASE)
_SPR_INNER = re.compile(r"\[([^\[\]]+)\]")
_SPR_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d+)?|\.\d+)(?:[eE][+-]?\d+)?$")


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


def _spr_number(text: str) -> float | int:
    value = float(text)
    return int(value) if value.is_integer() else value


def _spr_points(block: str) -> list[list[float | int]] | None:
    points = []
    for inner in _SPR_INNER.findall(block):
        parts = [p.strip().strip('"').strip("'") for p in inner.split(",")]
        if len(parts) != 2 or not all(_SPR_NUMBER.match(p) for p in parts):
            return None
        points.append([_spr_number(p) for p in parts])
    return points or None


def sprvla_style_parse(text: str) -> dict[str, Any]:
    """The public SPR code's approach: lazy regexes, per-coordinate number checks, ``ast.literal_eval``."""
    out: dict[str, Any] = {}
    if (depth := _SPR_DEPTH.search(text)) is not None:
        out["depth"] = [int(k) for k in _NAIVE_DEPTH.findall(depth.group(1))]
    if (count := _SPR_COUNT.search(text)) is not None:
        out["count"] = int(count.group(1))
    if (goals := _SPR_GOALS.search(text)) is not None:
        subtasks = []
        for goal in _SPR_GOAL.finditer(goals.group(1).strip()):
            description = _SPR_LEADING.sub("", goal.group(1).strip()).strip()
            coordinates = [c.strip() for c in goal.group(2).split(",")]
            if len(coordinates) == 2:
                try:
                    position = [float(coordinates[0]), float(coordinates[1])]
                except ValueError:
                    continue
                subtasks.append({"description": description, "position": position})
        out["subtask_points"] = subtasks
    if (trajectory := _SPR_TRAJECTORY.search(text)) is not None:
        out["trajectory"] = _spr_points(trajectory.group(1))
    if (actions := _SPR_ACTIONS.search(text)) is not None:
        out["actions"] = ast.literal_eval(actions.group(1))
    return out


def time_per_call(cases: dict[str, Callable[[], object]], batches: int, calls: int) -> dict[str, list[float]]:
    """Microseconds per call of each case, one figure per batch of ``calls`` calls.

    The cases take turns batch by batch, so a change in machine load touches them all alike and
    the ratios between them hold even on a shared machine.
    """
    for function in cases.values():
        for _ in range(calls):  # warm up caches and the regex engine
            function()
    figures: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(batches):
        for name, function in cases.items():
            function()  # untimed: the previous case has just filled the caches
            start = time.perf_counter()
            for _ in range(calls):
                function()
            figures[name].append((time.perf_counter() - start) / calls * 1e6)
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
    for name, read in (("naive", naive), ("SPRVLA-style", sprvla_style_parse(text))):
        if (
            read["count"] != plan.count
            or len(read["subtask_points"]) != len(plan.subtasks or ())
            or read["depth"] != list(plan.depth or ())
            or len(read["actions"]) != len(plan.actions or ())
        ):
            raise SystemExit(f"the {name} baseline did not read the answer")

    cases: dict[str, Callable[[], object]] = {
        "parse_plan (strict)": lambda: parse_plan(text),
        "parse_plan (lenient)": lambda: parse_plan(text, strict=False),
        "format_plan": lambda: format_plan(plan),
        "naive regex + json baseline": lambda: naive_parse(text),
        "SPRVLA-style regex + ast.literal_eval baseline": lambda: sprvla_style_parse(text),
        "Plan(...) construction alone": lambda: Plan(
            count=plan.count,
            subtasks=plan.subtasks,
            trajectory=plan.trajectory,
            depth=plan.depth,
            actions=plan.actions,
        ),
    }
    results: dict[str, dict[str, float]] = {}
    timed = time_per_call(cases, args.batches, args.calls)
    for name, figures in timed.items():
        deciles = statistics.quantiles(sorted(figures), n=10)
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

    def paired(top: str, bottom: str) -> float:  # the median over batches of same-round ratios
        return statistics.median(a / b for a, b in zip(timed[top], timed[bottom], strict=True))

    ours = "parse_plan (strict)"
    ratios = {
        "parse_plan_over_naive": paired(ours, "naive regex + json baseline"),
        "sprvla_style_over_parse_plan": paired("SPRVLA-style regex + ast.literal_eval baseline", ours),
        "plan_construction_share_of_parse": paired("Plan(...) construction alone", ours),
    }
    print(f"\nparse_plan / naive baseline: {ratios['parse_plan_over_naive']:.2f}x")
    print(f"SPRVLA-style baseline / parse_plan: {ratios['sprvla_style_over_parse_plan']:.2f}x")
    print(f"Plan(...) construction / parse_plan: {ratios['plan_construction_share_of_parse']:.2f}")

    if args.json is not None:
        payload = {
            "text_chars": len(text),
            "batches": args.batches,
            "calls_per_batch": args.calls,
            "python": platform.python_version(),
            "machine": platform.machine(),
            "results": results,
            "ratios": ratios,
        }
        args.json.write_text(json.dumps(payload, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
