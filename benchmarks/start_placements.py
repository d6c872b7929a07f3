"""Success by where the objects start: the recorded outcome of each fixed state beside its placement.

For one task, suite and policy of a results folder, each recorded row's initial state is reset in
the simulator (no policy runs) and its objects' start positions on the table are read; the script
prints one line per state and the success rate per region of the first goal's object: its
distance from the table's centre line (``|y|``), how far it sits towards the camera (``x``), and
the corners (``|x| > --corner-x`` and ``|y| > --corner-y``). docs/model.md (section 8.2) uses it::

    MUJOCO_GL=egl python benchmarks/start_placements.py benchmarks/results/stack --task stack \\
        --suite nominal --policy spr+no-monitor
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


def _rate(rows: Sequence[dict[str, Any]], keep: Callable[[dict[str, Any]], bool]) -> str:
    chosen = [r for r in rows if keep(r)]
    return f"{sum(r['success'] for r in chosen)}/{len(chosen)}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("results", type=Path, help="a folder with episodes.jsonl")
    p.add_argument("--task", required=True)
    p.add_argument("--suite", default="nominal")
    p.add_argument("--policy", required=True)
    p.add_argument("--corner-x", type=float, default=0.04, help="metres (default 0.04)")
    p.add_argument("--corner-y", type=float, default=0.03, help="metres (default 0.03)")
    args = p.parse_args(argv)

    from spr_reference.sim import EnvConfig, make_env

    path = args.results / "episodes.jsonl"
    try:
        records = [json.loads(line) for line in path.open()]
    except (OSError, json.JSONDecodeError) as err:
        print(f"start_placements: cannot read {path}: {err}", file=sys.stderr)
        return 2
    rows = [
        r
        for r in records
        if r.get("task") == args.task and r.get("suite") == args.suite and r.get("policy") == args.policy
        and r.get("status") == "ok" and isinstance(r.get("init_state"), int) and r["init_state"] >= 0
    ]  # fmt: skip
    if not rows:
        print(f"start_placements: no fixed-state rows of {args.task}/{args.suite}/{args.policy} in {path}")
        return 2
    env = make_env(args.task, EnvConfig(image_size=64))
    print("state success " + " ".join(f"{name}(x, y)" for name in env.observe(render=False).objects))
    for row in sorted(rows, key=lambda r: r["init_state"]):
        objects = env.reset(row["init_state"], render=False).objects
        row["xy"] = {name: (float(pose.pos[0]), float(pose.pos[1])) for name, pose in objects.items()}
        where = " ".join(f"({x:+.3f}, {y:+.3f})" for x, y in row["xy"].values())
        print(f"{row['init_state']:5d} {'yes' if row['success'] else 'no ':>7} {where}")
    first = env.goals[0].obj if env.goals else next(iter(rows[0]["xy"]))
    env.close()

    def x(r: dict[str, Any]) -> float:
        return r["xy"][first][0]

    def y(r: dict[str, Any]) -> float:
        return abs(r["xy"][first][1])

    cx, cy = args.corner_x, args.corner_y

    def corner(r: dict[str, Any]) -> bool:
        return abs(x(r)) > cx and y(r) > cy

    print(f"\nsuccess by where {first} starts ({len(rows)} states):")
    regions: list[tuple[str, Callable[[dict[str, Any]], bool]]] = [
        (f"|y| < {cy} (near the centre line)", lambda r: y(r) < cy),
        (f"x > {cx} (towards the camera)", lambda r: x(r) > cx),
        (f"corners (|x| > {cx}, |y| > {cy})", corner),
    ]
    for label, keep in regions:
        print(f"  {label}: {_rate(rows, keep)}, elsewhere {_rate(rows, lambda r, k=keep: not k(r))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
