"""Re-run recorded closed-loop episodes and compare them with what was recorded.

Run::

    MUJOCO_GL=egl python benchmarks/verify_results.py benchmarks/results/lift --sample 20 --seed 0
    MUJOCO_GL=egl python benchmarks/verify_results.py benchmarks/results/libero_object_fast_held  # every row
    # the failures of one policy, re-run: do they reproduce, and how did each fail (failure modes)
    MUJOCO_GL=egl python benchmarks/verify_results.py DIR --policy spr+no-monitor --suite nominal --failed

Each recorded row of ``<dir>/episodes.jsonl`` names its task, suite, policy, episode (initial
state), seed, step limit, image size and offscreen multisamples (``render_samples``; a row without
it was rendered with the model's own); the row is re-run with the checkpoints it was recorded
with when they are committed here: a ``checkpoints`` folder given relative to the repository root
that exists in it (``benchmarks/checkpoints/<name>/``, a model kept for the results recorded with
it). Any other row is re-run with the **shipped** checkpoints (a row recorded with a scratch
folder is re-run with the shipped files). A row whose ``checkpoint_sha256`` differs from the
re-run's file is reported as such. ``success``, ``steps``, ``success_step`` and ``rewinds`` must
match. Exit status 1 when any row differs.

Every re-run also says what the simulator saw (``spr_reference.eval.failure_modes``): each line
names the episode's failure mode, and the summary counts them per task, so the failures of a
recorded run can be explained without re-recording it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import random
import sys
import tempfile
from pathlib import Path

from spr_reference.eval import EpisodeJob, load_records, run_job
from spr_reference.eval.episode import close_envs

COMPARED = ("success", "steps", "success_step", "rewinds")
ROOT = Path(__file__).resolve().parent.parent


def committed_checkpoints(recorded: object) -> str | None:
    """The row's checkpoint folder when it is committed in the repository, else ``None`` (shipped).

    Only a path relative to the repository root counts, returned absolute so the re-run does not
    depend on the working directory.
    """
    if not isinstance(recorded, str) or Path(recorded).is_absolute():
        return None
    folder = ROOT / recorded
    return str(folder) if folder.is_dir() else None


def job_from_record(record: dict[str, object], log_dir: str) -> EpisodeJob:
    """The job that recorded ``record``, with logs under ``log_dir``.

    Its checkpoints are the recorded folder when it is committed here, else the shipped ones
    (:func:`committed_checkpoints`).

    A row of a named monitor config records it as ``{"name": NAME, **config}``; the job takes it
    back as ``(NAME, config JSON)``, the form ``spr eval`` hands its workers.
    """
    fields = {f.name for f in dataclasses.fields(EpisodeJob)}
    recorded = {k: record[k] for k in fields if k in record}  # older rows lack newer fields' defaults
    named = recorded.get("monitor_config")
    if isinstance(named, dict):
        config = {k: v for k, v in named.items() if k != "name"}
        recorded["monitor_config"] = (str(named["name"]), json.dumps(config))
    checkpoints = committed_checkpoints(record.get("checkpoints"))
    return EpisodeJob(**{**recorded, "checkpoints": checkpoints, "log_dir": log_dir})


def rerun(record: dict[str, object], log_dir: str) -> dict[str, object]:
    """Run the recorded row's episode again (its checkpoints: :func:`job_from_record`)."""
    return run_job(job_from_record(record, log_dir))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, help="a folder with episodes.jsonl")
    parser.add_argument("--sample", type=int, default=0, help="re-run this many random rows (0: all)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the row sample")
    parser.add_argument("--policy", default=None, help="only the rows of this policy")
    parser.add_argument("--suite", default=None, help="only the rows of this suite")
    parser.add_argument("--failed", action="store_true", help="only the rows recorded as failures")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    rows = sorted(
        (
            r
            for r in load_records(args.results)
            if r.get("status") == "ok"
            and args.policy in (None, r.get("policy"))
            and args.suite in (None, r.get("suite"))
            and not (args.failed and r.get("success"))
        ),
        key=lambda r: r["job_id"],
    )
    if args.sample:
        rows = random.Random(args.seed).sample(rows, min(args.sample, len(rows)))
    differ = 0
    modes: dict[str, dict[str, int]] = {}
    with tempfile.TemporaryDirectory() as logs:
        for n, row in enumerate(rows, 1):
            new = rerun(row, logs)
            problems = [
                f"{k}: recorded {row.get(k)!r}, now {new.get(k)!r}"
                for k in COMPARED
                if row.get(k) != new.get(k)
            ]
            recorded_hash, shipped_hash = row.get("checkpoint_sha256"), new.get("checkpoint_sha256")
            if recorded_hash is not None and recorded_hash != shipped_hash:
                problems.insert(0, "recorded with other checkpoint bytes than the re-run's file")
            if new.get("status") != "ok":
                problems = [f"crashed: {new.get('error')}"]
            differ += bool(problems)
            status = "DIFFERS " + "; ".join(problems) if problems else "same"
            mode = str(new.get("failure_mode"))
            per_task = modes.setdefault(str(row["task"]), {})
            per_task[mode] = per_task.get(mode, 0) + 1
            seen = f"{mode}; grasp {new.get('grasp')}"
            print(f"[{n}/{len(rows)}] {row['job_id']}: {status} ({seen})", flush=True)
    close_envs()
    summary = {"rows": len(rows), "differ": differ, "results": str(args.results), "failure_modes": modes}
    print(json.dumps(summary))
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
