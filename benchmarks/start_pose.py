"""How far a perturbed start puts the gripper from the nominal one, and success by that distance.

For each selected row of a results folder (a suite that moves the arm's start, ``robot-init``),
the episode's initial state is set up twice, without and with its recorded perturbation (its
task, suite, state and seed), and the gripper's offset between the two is read: how far it moved
(cm) and by how much it turned (degrees). It prints one line per row, then success binned by each.
With ``--track N`` it also re-runs the first N rows (exactly as recorded; a reading hook only)
and prints the gripper's rotation from the nominal start pose at steps 0, 40, ..., 240: whether
the policy ever turns the gripper back. docs/results.md ("robot-init in the closed loop") uses it::

    MUJOCO_GL=egl python benchmarks/start_pose.py benchmarks/results/libero_object_fast_robot_init \\
        --policy spr+no-monitor
    MUJOCO_GL=egl python benchmarks/start_pose.py benchmarks/results/libero_object_fast_robot_init \\
        --policy spr+no-monitor --outcome failure --track 3
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROTATION_BINS = (0.0, 3.0, 6.0, 9.0, 180.0)
DISTANCE_BINS = (0.0, 2.0, 3.0, 4.0, 6.0, 100.0)
TRACK_STEPS = (0, 40, 80, 120, 160, 200, 240)


def _rotation_deg(a: Any, b: Any) -> float:
    """Degrees of the rotation between two 3 x 3 rotation matrices."""
    cos = (float(np.trace(np.asarray(a).T @ np.asarray(b))) - 1.0) / 2.0
    return float(np.degrees(np.arccos(max(-1.0, min(1.0, cos)))))


def _grip_matrix(env: Any) -> Any:
    return env.sim.data.site_xmat[env._grip_site_id].reshape(3, 3).copy()


def _binned(rows: list[dict[str, Any]], key: str, edges: tuple[float, ...], unit: str) -> None:
    for lo, hi in itertools.pairwise(edges):
        group = [r for r in rows if lo <= r[key] < hi]
        if group:
            won = sum(r["success"] for r in group)
            print(f"{key} {lo:g}-{hi:g} {unit}: {won}/{len(group)} succeeded ({100 * won / len(group):.0f}%)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("results", type=Path, help="a folder with episodes.jsonl")
    p.add_argument("--policy", default=None)
    p.add_argument("--suite", default="robot-init")
    p.add_argument("--task", default=None, help="only this task's rows, e.g. libero_object/1")
    p.add_argument("--episode", type=int, default=None, help="only this episode's rows")
    p.add_argument("--outcome", choices=("success", "failure"), default=None)
    p.add_argument("--track", type=int, default=0, help="re-run this many rows and follow the gripper")
    args = p.parse_args(argv)

    from verify_results import job_from_record  # benchmarks/, beside this script

    from spr_reference.eval.episode import run_job
    from spr_reference.eval.suites import suite_setup
    from spr_reference.sim import EnvConfig, make_env

    rows = [json.loads(line) for line in (args.results / "episodes.jsonl").open()]
    chosen = [
        r
        for r in rows
        if r["suite"] == args.suite
        and (args.policy is None or r["policy"] == args.policy)
        and (args.task is None or r["task"] == args.task)
        and (args.episode is None or r["episode"] == args.episode)
        and (args.outcome is None or r["success"] == (args.outcome == "success"))
    ]
    offsets: list[dict[str, Any]] = []
    starts: dict[str, Any] = {}
    for task in sorted({r["task"] for r in chosen}):
        env = make_env(task, EnvConfig(image_size=128))
        for row in [r for r in chosen if r["task"] == task]:
            env.set_perturbations(None)
            env.reset(init_state=row["init_state"], render=False)
            pos0, rot0 = env.grip_pos.copy(), _grip_matrix(env)
            env.set_perturbations(
                suite_setup(row["suite"], task, episode=row["episode"], seed=row["seed"]).perturbations
            )
            env.reset(init_state=row["init_state"], render=False)
            starts[row["job_id"]] = rot0
            offsets.append(
                {
                    "job_id": row["job_id"],
                    "success": row["success"],
                    "moved_cm": round(100 * float(np.linalg.norm(env.grip_pos - pos0)), 2),
                    "turned_deg": round(_rotation_deg(rot0, _grip_matrix(env)), 2),
                }
            )
            print(json.dumps(offsets[-1]), flush=True)
        env.close()
    _binned(offsets, "turned_deg", ROTATION_BINS, "deg")
    _binned(offsets, "moved_cm", DISTANCE_BINS, "cm")

    for row in chosen[: args.track]:
        turned: list[float] = []
        rot0 = starts[row["job_id"]]

        def read_turn(
            env: Any, observation: Any, action: Any, rot0: Any = rot0, turned: list[float] = turned
        ) -> None:
            turned.append(_rotation_deg(rot0, _grip_matrix(env)))

        job = job_from_record(row, "/tmp/start_pose_logs")
        out = run_job(job, hooks=[read_turn])
        same = out["success"] == row["success"] and out["steps"] == row["steps"]
        at = {s: round(turned[min(s, len(turned) - 1)], 1) for s in TRACK_STEPS}
        print(
            json.dumps(
                {"job_id": row["job_id"], "reproduced": same, "success": out["success"], "turned_deg_at": at}
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
