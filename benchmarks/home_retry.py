"""After a rewind driven home (``+home``): how close is the scene to the episode's step 0?

For each selected row of a results folder with a rewind, the episode is re-run exactly as
recorded, with a hook that keeps, at every rendered step, the policy image, the arm's joints, the
grip site and the task's object. Printed per row: at the first query after the first rewind
(its start plus ``--rewind-steps`` env steps), against step 0: the grip site's distance (cm) and
turn (degrees), the joints' distance (rad), how far the object moved (cm) and the mean absolute
difference of the policy images (0-255); and, for scale, the image difference between steps 0
and 8 of the same episode. docs/results.md ("a rewind driven home") uses it::

    MUJOCO_GL=egl python benchmarks/home_retry.py benchmarks/results/libero_object_home_faults \\
        --policy spr+cal_app+home --fault push_arm --limit 6
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("results", type=Path, help="a folder with episodes.jsonl")
    p.add_argument("--policy", default="spr+cal_app+home")
    p.add_argument("--suite", default=None)
    p.add_argument("--fault", default=None, help="only rows whose first fault is of this kind")
    p.add_argument("--limit", type=int, default=6, help="rows with a rewind, in file order")
    p.add_argument("--rewind-steps", type=int, default=24, help="env steps of one rewind (3 queries of 8)")
    args = p.parse_args(argv)

    from verify_results import job_from_record  # benchmarks/, beside this script

    from spr_reference.eval.episode import run_job
    from spr_reference.sim.geometry import rotation_error

    seen: dict[int, dict[str, Any]] = {}

    def keep(env: Any, observation: Any, action: Any) -> None:
        if observation.image is not None:
            obj = env.object_pose(env.goals[0].obj).pos if env.goals else np.zeros(3)
            seen[observation.step] = {
                "image": observation.image.astype(np.int16),
                "joints": np.array(observation.joint_pos),
                "pos": np.array(observation.eef_pos),
                "rot": np.array(env.grip_rotation),
                "obj": np.array(obj),
            }

    rows = [json.loads(line) for line in (args.results / "episodes.jsonl").open()]
    chosen = [
        r
        for r in rows
        if r["policy"] == args.policy
        and r.get("rewind_steps")
        and (args.suite is None or r["suite"] == args.suite)
        and (args.fault is None or (r["faults"] and r["faults"][0][0] == args.fault))
    ][: args.limit]
    for row in chosen:
        seen.clear()
        out = run_job(job_from_record(row, "/tmp/home_retry_logs"), hooks=[keep])
        back = row["rewind_steps"][0] + args.rewind_steps
        start, after = seen[0], seen.get(back)
        if after is None:
            print(json.dumps({"job_id": row["job_id"], "error": f"no rendered step {back}"}), flush=True)
            continue
        turn = float(np.linalg.norm(rotation_error(after["rot"], start["rot"])))
        moved = float(np.linalg.norm(after["obj"][:2] - start["obj"][:2]))
        print(
            json.dumps(
                {
                    "job_id": row["job_id"],
                    "reproduced": out["success"] == row["success"] and out["steps"] == row["steps"],
                    "success": out["success"],
                    "rewind_at": row["rewind_steps"][0],
                    "compared_step": back,
                    "grip_cm": round(100 * float(np.linalg.norm(after["pos"] - start["pos"])), 2),
                    "grip_deg": round(float(np.degrees(turn)), 2),
                    "joints_rad": round(float(np.linalg.norm(after["joints"] - start["joints"])), 3),
                    "object_moved_cm": round(100 * moved, 2),
                    "image_diff": round(float(np.abs(after["image"] - start["image"]).mean()), 2),
                    "image_diff_step8": round(float(np.abs(seen[8]["image"] - start["image"]).mean()), 2)
                    if 8 in seen
                    else None,
                }
            ),
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
