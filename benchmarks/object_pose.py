"""Where the object ends up: re-run recorded episodes and read its tilt and displacement.

For each selected row of a results folder, the episode is re-run exactly as recorded (its task,
suite, policy, state, seed and limit) with a hook that reads the task's object from the
simulator; it prints whether the episode reproduced, the object's tilt from upright (degrees) and
how far it moved on the table (cm) ``--after`` steps after the episode's first fault (or at step
``--after`` without one), and its tilt at the end. docs/results.md ("can a rewind rescue a drop
or a fault?") uses it::

    MUJOCO_GL=egl python benchmarks/object_pose.py benchmarks/results/libero_object_fast_drop_rewind \\
        --policy spr+no-monitor --outcome success --limit 12 --after 35
    MUJOCO_GL=egl python benchmarks/object_pose.py benchmarks/results/libero_object_fast_detection \\
        --suite faults --fault knock_object --outcome failure --limit 9 --after 20
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np


def _tilt(quat: Any) -> float:
    """Degrees between the body's z axis and the world's (quaternion w, x, y, z)."""
    _, x, y, _ = quat
    return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("results", type=Path, help="a folder with episodes.jsonl")
    p.add_argument("--policy", default=None)
    p.add_argument("--suite", default=None)
    p.add_argument("--fault", default=None, help="only rows whose first fault is of this kind")
    p.add_argument("--outcome", choices=("success", "failure"), default=None)
    p.add_argument("--limit", type=int, default=10, help="rows, in file order")
    p.add_argument("--after", type=int, default=35, help="steps after the first fault")
    args = p.parse_args(argv)

    from verify_results import job_from_record  # benchmarks/, beside this script

    from spr_reference.eval.episode import run_job

    poses: list[tuple[float, Any]] = []

    def read_pose(env: Any, observation: Any, action: Any) -> None:
        """After the reset and each step: the task's first object's tilt and position."""
        if env.goals:
            pose = env.object_pose(env.goals[0].obj)
            poses.append((_tilt(pose.quat), np.array(pose.pos)))

    rows = [json.loads(line) for line in (args.results / "episodes.jsonl").open()]
    chosen = [
        r
        for r in rows
        if (args.policy is None or r["policy"] == args.policy)
        and (args.suite is None or r["suite"] == args.suite)
        and (args.fault is None or (r["faults"] and r["faults"][0][0] == args.fault))
        and (args.outcome is None or r["success"] == (args.outcome == "success"))
    ][: args.limit]
    for row in chosen:
        poses.clear()
        job = job_from_record(row, "/tmp/object_pose_logs")
        out = run_job(job, hooks=[read_pose])
        at = (out["faults"][0][1] if out["faults"] else 0) + args.after
        tilt, pos = poses[min(at, len(poses) - 1)]
        moved = 100 * float(np.linalg.norm(pos[:2] - poses[0][1][:2]))
        same = out["success"] == row["success"] and out["steps"] == row["steps"]
        print(
            json.dumps(
                {
                    "job_id": row["job_id"],
                    "reproduced": same,
                    "success": out["success"],
                    "failure_mode": out["failure_mode"],
                    "step": at,
                    "tilt_deg": round(tilt),
                    "moved_cm": round(moved, 1),
                    "tilt_end_deg": round(poses[-1][0]),
                }
            ),
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
