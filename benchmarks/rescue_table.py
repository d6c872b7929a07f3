"""Rescued, lost and false rewinds of each monitored policy against its unmonitored pair, by kind of episode.

Reads a results folder's ``episodes.jsonl`` (no simulation). A monitored row pairs with the
``--baseline`` row of the same task, suite and episode. For each policy it prints, per kind of
episode (the suite, or for ``faults`` the fault of the episode: the suite cycles drop, knock,
push, block by episode), the successes of both, how many the monitor rewound, the unmonitored
failures it rescued, the unmonitored successes it lost and those it rewound (false rewinds);
then the rescues by the step of the first rewind, and which detectors fired in the rescued
episodes. docs/results.md ("the empty-grasp detector") uses it::

    python benchmarks/rescue_table.py benchmarks/results/libero_object_home_faults

``--limit N`` reads rows recorded with a longer step limit as if they had stopped at step ``N``:
a success counts when it came by step ``N``, a rewind when it started before it. That is exact
when an episode's first ``N`` steps do not depend on its limit (in this harness they do not:
the 280-step rows of ``libero_object_home_robot_init`` and ``_nominal`` and their 560-step
re-runs agree row for row over the first 280 steps)::

    python benchmarks/rescue_table.py benchmarks/results/libero_object_home_faults --limit 280
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

FAULT_CYCLE = ("drop", "knock", "push", "block")
"""The fault of a ``faults`` episode, by episode index modulo 4 (spr_reference.eval.suites)."""


def kind(row: dict[str, Any]) -> str:
    """The suite, or for ``faults`` the fault its episode index gives."""
    return FAULT_CYCLE[row["episode"] % 4] if row["suite"] == "faults" else row["suite"]


def band(step: int | None, edges: tuple[int, ...]) -> str:
    """The first-rewind band of ``step``: ``none``, ``<= e`` for the first edge it is under, or ``> last``."""
    if step is None:
        return "none"
    for edge in edges:
        if step <= edge:
            return f"<= {edge}"
    return f"> {edges[-1]}"


REQUIRED = ("task", "suite", "policy", "episode", "success", "rewinds", "rewind_steps", "fired")
"""The keys of a recorded row this table reads."""


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The finished (``status`` ok) rows of ``path``.

    Raises:
        ValueError: a line is not JSON or lacks one of :data:`REQUIRED` (the message names the line).
    """
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}:{number}: not JSON ({err})") from None
        if row.get("status") != "ok":
            continue
        missing = [key for key in REQUIRED if key not in row]
        if missing:
            raise ValueError(f"{path}:{number}: a row without {', '.join(missing)}")
        rows.append(row)
    return rows


def at_limit(rows: list[dict[str, Any]], limit: int) -> list[dict[str, Any]]:
    """``rows`` as if each episode had stopped at step ``limit`` (module docstring).

    Raises:
        ValueError: a row was recorded with a limit under ``limit``, or lacks ``success_step`` or
            ``max_steps``.
    """
    cut = []
    for r in rows:
        if "max_steps" not in r or "success_step" not in r:
            raise ValueError(f"--limit {limit}: row {r.get('job_id', '?')} has no max_steps or success_step")
        if r["max_steps"] < limit:
            raise ValueError(f"--limit {limit}: row {r.get('job_id', '?')} stopped at {r['max_steps']} steps")
        starts = [step for step in r["rewind_steps"] if step < limit]
        success = bool(r["success"]) and r["success_step"] is not None and r["success_step"] <= limit
        cut.append(
            {**r, "success": success, "rewind_steps": starts, "rewinds": len(starts), "max_steps": limit}
        )
    return cut


def pair_tables(
    rows: list[dict[str, Any]], policy: str, baseline: str, edges: tuple[int, ...]
) -> tuple[dict[str, Counter[str]], dict[str, Counter[str]], Counter[str]]:
    """Per kind of episode (and ``all``) the counts of ``policy`` against its ``baseline`` pairs, the
    unmonitored failures by first-rewind band (``n``, ``rescued``), and the detectors that fired in
    the rescued episodes. Rows without a pair are left out."""
    base = {(r["task"], r["suite"], r["episode"]): r for r in rows if r["policy"] == baseline}
    tally: dict[str, Counter[str]] = defaultdict(Counter)
    timing: dict[str, Counter[str]] = defaultdict(Counter)
    fired: Counter[str] = Counter()
    for r in rows:
        pair = base.get((r["task"], r["suite"], r["episode"]))
        if r["policy"] != policy or pair is None:
            continue
        for key in (kind(r), "all"):
            c = tally[key]
            c["n"] += 1
            c["base"] += pair["success"]
            c["monitored"] += r["success"]
            c["rewound"] += r["rewinds"] > 0
            if pair["success"]:
                c["lost"] += not r["success"]
                c["false"] += r["rewinds"] > 0
            else:
                c["rescued"] += r["success"]
        if not pair["success"]:
            first = r["rewind_steps"][0] if r["rewind_steps"] else None
            where = timing[band(first, edges)]
            where["n"] += 1
            where["rescued"] += r["success"]
            if r["success"]:
                fired.update(r["fired"].keys())
    return tally, timing, fired


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("results", type=Path, help="a folder with episodes.jsonl")
    p.add_argument("--baseline", default="spr+no-monitor", help="the unmonitored policy")
    p.add_argument("--edges", default="136,200", help="first-rewind step bands (default 136,200)")
    p.add_argument("--limit", type=int, default=None, help="read the rows as if stopped at this step")
    args = p.parse_args(argv)
    path = args.results / "episodes.jsonl"
    try:
        edges = tuple(int(e) for e in args.edges.split(","))
    except ValueError:
        print(f"rescue_table: --edges {args.edges!r}: integers separated by commas", file=sys.stderr)
        return 2
    try:
        rows = read_rows(path)
        if args.limit is not None:
            rows = at_limit(rows, args.limit)
    except (OSError, ValueError) as err:
        print(f"rescue_table: {err}", file=sys.stderr)
        return 2
    if not any(r["policy"] == args.baseline for r in rows):
        print(f"rescue_table: no {args.baseline} rows in {path}", file=sys.stderr)
        return 2
    for policy in sorted({r["policy"] for r in rows} - {args.baseline}):
        tally, timing, fired = pair_tables(rows, policy, args.baseline, edges)
        print(f"## {policy} against {args.baseline}\n")
        print("| episodes | n | unmonitored | monitored | rewound | rescued | lost | false rewinds |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|")
        for key in sorted(tally, key=lambda k: (k == "all", k)):
            c = tally[key]
            fails = c["n"] - c["base"]
            print(
                f"| {key} | {c['n']} | {c['base']} | {c['monitored']} | {c['rewound']} | "
                f"{c['rescued']}/{fails} | {c['lost']}/{c['base']} | {c['false']}/{c['base']} |"
            )
        order = ["none", *(f"<= {e}" for e in edges), f"> {edges[-1]}"]
        shown = ", ".join(f"{b}: {timing[b]['rescued']}/{timing[b]['n']}" for b in order if b in timing)
        print(f"\nunmonitored failures rescued, by the step of the first rewind: {shown}")
        print(f"detectors that fired in the rescued episodes (episodes): {dict(sorted(fired.items()))}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
