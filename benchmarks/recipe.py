"""One command per shipped model: collect, curate, train, export, evaluate; resumable at every stage.

Run::

    MUJOCO_GL=egl python benchmarks/recipe.py libero_object --demos 30 --out runs/recipe-libero_object
    MUJOCO_GL=egl python benchmarks/recipe.py lift --demos 40 --stop-after train
    MUJOCO_GL=egl python benchmarks/recipe.py libero_object --faults drop-lifted,drop,knock --fault-every 3

Stages (each skipped when its output is complete, so rerunning the same command resumes):

1. ``collect``: ``spr collect`` per task, fresh initial states from the task's own sampler
   (``--init-states random``: never the benchmark's fixed evaluation states), ``--jobs`` at a time;
   a task's file appears atomically when its demos are done. ``--faults KINDS --fault-every K``
   (passed to ``spr collect``, checked before anything runs) makes every K-th episode a recovery
   demo; a rerun refuses demo files collected with other fault settings (give another ``--out``).
2. ``curate``: ``spr curate`` per task (resumes by itself).
3. ``train``: ``spr train`` on every task's records (resumes from its latest checkpoint).
4. ``export``: the float16 checkpoint ``<out>/checkpoints/<suite>.safetensors``.
5. ``eval``: ``spr eval`` on the 50 fixed initial states of every task (held out: no demo comes
   from them), without the monitor (resumes by itself).

Throughput: two collectors (one core each, ``LP_NUM_THREADS=1``) record about 2 demos/min of
LIBERO-Object with the wrist camera on this 2-core machine when nothing else runs.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

SUITES = {
    "libero_object": [f"libero_object/{i}" for i in range(10)],
    "libero_spatial": [f"libero_spatial/{i}" for i in range(10)],
    "lift": ["lift"],
    "stack": ["stack"],
}
CONFIGS = Path(__file__).resolve().parent.parent / "src" / "spr_reference" / "model" / "configs"


def _spr(*args: str) -> list[str]:
    return [sys.executable, "-m", "spr_reference.cli", *args]


def _log(message: str) -> None:
    print(f"[recipe {time.strftime('%H:%M:%S')}] {message}", flush=True)


def _run(cmd: list[str]) -> None:
    _log(" ".join(cmd[2:] if cmd[1] == "-m" else cmd))
    subprocess.run(cmd, check=True)


def fault_settings(args: argparse.Namespace) -> dict[str, Any] | None:
    """The ``faults`` entry ``spr collect`` records for ``--faults``/``--fault-every`` (``None``: none).

    Raises:
        SystemExit: a bad value (the message names the flag and the value).
    """
    from spr_reference.collect import fault_schedule

    try:
        schedule = fault_schedule(args.faults, args.fault_every)
    except ValueError as err:
        raise SystemExit(f"recipe: {err}") from None
    return None if schedule is None else schedule.settings()


def _recorded_faults(path: Path) -> Any:
    """The ``faults`` entry of a demo file's recorded settings (``None`` when it has none)."""
    import json

    import h5py

    with h5py.File(path, "r") as handle:
        return json.loads(handle["data"].attrs.get("env_args", "{}")).get("faults")


def collect(tasks: list[str], out: Path, args: argparse.Namespace) -> None:
    """Collect every task's demos, ``args.jobs`` tasks at a time.

    Raises:
        SystemExit: a collector failed, or a demo file from an earlier run has other fault settings.
    """
    demos = out / "demos"
    demos.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "LP_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}  # one core per collector
    wanted = fault_settings(args)
    pending = []
    for task in tasks:
        path = demos / f"{task.replace('/', '_')}.hdf5"
        if not path.is_file():
            pending.append(task)
        elif (found := _recorded_faults(path)) != wanted:
            raise SystemExit(
                f"recipe: {path} was collected with faults {found}, not {wanted}; "
                "use another --out or the same --faults/--fault-every"
            )
    running: list[subprocess.Popen[bytes]] = []
    while pending or running:
        while pending and len(running) < args.jobs:
            task = pending.pop(0)
            cmd = _spr("collect", "--task", task, "--episodes", str(args.demos), "--image-size",
                       str(args.image_size), "--init-states", "random", "--start-state", str(args.seed),
                       "--out", str(demos / f"{task.replace('/', '_')}.hdf5"), "--quiet")  # fmt: skip
            if args.wrist:
                cmd.append("--wrist")
            if args.faults is not None:
                cmd += ["--faults", args.faults, "--fault-every", str(args.fault_every or 1)]
            _log(f"collect {task}")
            running.append(subprocess.Popen(cmd, env=env))
        time.sleep(2)
        for proc in [p for p in running if p.poll() is not None]:
            running.remove(proc)
            if proc.returncode:
                raise SystemExit(f"collection failed ({proc.args}), exit {proc.returncode}")


def curate(tasks: list[str], out: Path) -> list[Path]:
    """Curate every task's demos (``spr curate`` resumes a partial folder); returns the folders."""
    folders = []
    for task in tasks:
        name = task.replace("/", "_")
        folder = out / "records" / name
        done = folder / ".recipe-complete"
        if not done.is_file():
            _run(_spr("curate", str(out / "demos" / f"{name}.hdf5"), str(folder), "--quiet"))
            done.write_text("")
        folders.append(folder)
    return folders


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("suite", choices=sorted(SUITES))
    parser.add_argument("--demos", type=int, default=30, help="demos per task (default 30)")
    parser.add_argument("--config", type=Path, default=None, help="training config (default: the suite's)")
    parser.add_argument("--out", type=Path, default=None, help="default runs/recipe-<suite>")
    parser.add_argument("--image-size", type=int, default=128)
    parser.add_argument("--no-wrist", dest="wrist", action="store_false", help="no wrist camera")
    parser.add_argument("--seed", type=int, default=0, help="first fresh-state seed (default 0)")
    parser.add_argument("--jobs", type=int, default=2, help="collectors at a time (default 2)")
    parser.add_argument(
        "--faults",
        default=None,
        metavar="KINDS",
        help="recovery demos: spr collect --faults (e.g. drop,knock)",
    )
    parser.add_argument(
        "--fault-every", type=int, default=None, metavar="K", help="spr collect --fault-every (default 1)"
    )
    parser.add_argument("--episodes", type=int, default=50, help="evaluation states per task (default 50)")
    parser.add_argument("--workers", type=int, default=2, help="evaluation workers (default 2)")
    parser.add_argument(
        "--stop-after", choices=("collect", "curate", "train", "export", "eval"), default="eval"
    )
    args = parser.parse_args()
    tasks = SUITES[args.suite]
    out = args.out or Path("runs") / f"recipe-{args.suite}"
    config = args.config or CONFIGS / f"{args.suite}.json"
    fault_settings(args)  # bad values stop the recipe before anything runs
    collect(tasks, out, args)
    if args.stop_after == "collect":
        return
    work = out
    folders = curate(tasks, out)
    if args.stop_after == "curate":
        return
    _run(_spr("train", "--data", *map(str, folders), "--config", str(config), "--out", str(work / "train")))
    if args.stop_after == "train":
        return
    exported = work / "checkpoints" / f"{args.suite}.safetensors"
    if not exported.is_file():
        from spr_reference.model import export_checkpoint

        exported.parent.mkdir(parents=True, exist_ok=True)
        export_checkpoint(work / "train" / "model.safetensors", exported)
        _log(f"exported {exported}")
    if args.stop_after == "export":
        return
    _run(_spr("eval", "--tasks", args.suite, "--suite", "nominal", "--policies", "spr+no-monitor",
              "--episodes", str(args.episodes), "--workers", str(args.workers), "--checkpoints",
              str(exported.parent), "--out", str(work / "eval"), "--quiet"))  # fmt: skip


if __name__ == "__main__":
    main()
