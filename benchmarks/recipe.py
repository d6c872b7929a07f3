"""One command per shipped model: collect, curate, train, export, evaluate; resumable at every stage.

Run::

    MUJOCO_GL=egl python benchmarks/recipe.py libero_object --demos 30 --out runs/recipe-libero_object
    MUJOCO_GL=egl python benchmarks/recipe.py lift --demos 40 --stop-after train
    MUJOCO_GL=egl python benchmarks/recipe.py stack --demos 300 --out runs/recipe-stack
    MUJOCO_GL=egl python benchmarks/recipe.py libero_spatial --demos 40 --out runs/recipe-spatial
    MUJOCO_GL=egl python benchmarks/recipe.py libero_10 --demos 40 --out runs/recipe-libero_10
    MUJOCO_GL=egl python benchmarks/recipe.py libero_object --faults drop-lifted,drop,knock --fault-every 3
    MUJOCO_GL=egl python benchmarks/recipe.py libero_object --demos 55,30,55,30,55,30,30,55,30,55 \
        --config src/spr_reference/model/configs/libero_object_fast.json --out runs/recipe-fast
    MUJOCO_GL=egl python benchmarks/recipe.py libero_object --demos 55,30,55,30,55,30,30,55,30,55 \
        --config src/spr_reference/model/configs/libero_object_fast.json --out runs/recipe-fast \
        --variant baseline

Stages (each skipped when its output is complete, so rerunning the same command resumes):

1. ``collect``: ``spr collect`` per task, fresh initial states from the task's own sampler
   (``--init-states random``: never the benchmark's fixed evaluation states), in chunks of
   ``--chunk-demos`` (chunk ``k`` from seed ``--seed + 1000 k``), ``--jobs`` chunks at a time,
   every task's first chunk before any second one; a chunk's file appears atomically when its
   demos are done, so a stopped run loses at most the chunks in progress. The frames are
   rendered with the training config's ``model.render_samples`` (``spr collect
   --render-samples``). ``--faults KINDS --fault-every K``
   (passed to ``spr collect``, checked before anything runs) makes every K-th episode a recovery
   demo; ``--demo-suite NAME`` (passed as ``spr collect --suite``: one of ``spr eval``'s
   perturbation suites, ``robot-init``, ``layout``...) records every demo under that suite. A
   rerun refuses demo files collected with other fault, suite or multisample settings (give
   another ``--out``).
2. ``curate``: ``spr curate`` per chunk (resumes by itself).
3. ``train``: ``spr train`` on every task's records (resumes from its latest checkpoint), in
   ``<out>/train`` (``<out>/train-<variant>`` for another ``--variant``: an ablation trained on
   the same demos and records, which a second command with the same ``--out`` reuses).
4. ``export``: the float16 checkpoint ``<out>/checkpoints/<suite>[-<variant>].safetensors``.
5. ``eval``: ``spr eval`` on the 50 fixed initial states of every task of the recipe (held out: no
   demo comes from them; for ``libero_10`` the six pick-and-place tasks the scripted expert
   covers), without the monitor (resumes by itself): policy ``spr+no-monitor``, or ``baseline``
   / ``no-rewind`` for those variants, in ``<out>/eval[-<variant>]``.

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

from spr_reference.model.config import CONFIGS
from spr_reference.sim.tasks import LIBERO_10_PICK_PLACE

SUITES = {
    "libero_object": [f"libero_object/{i}" for i in range(10)],
    "libero_spatial": [f"libero_spatial/{i}" for i in range(10)],
    "libero_10": [f"libero_10/{i}" for i in LIBERO_10_PICK_PLACE],  # the tasks the scripted expert covers
    "lift": ["lift"],
    "stack": ["stack"],
}
EVAL_POLICIES = {"full": "spr+no-monitor", "baseline": "baseline", "no_rewind": "no-rewind"}
"""Variant -> the ``spr eval`` policy that plays its checkpoint without the monitor."""


def default_config(suite: str) -> Path:
    """The training config a suite's recipe uses unless ``--config`` names another."""
    return CONFIGS / f"{suite}.json"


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


def _recorded(path: Path) -> tuple[Any, Any, Any]:
    """The ``faults`` entry, the frames' multisamples and the ``suite`` of a demo file's settings."""
    import json

    import h5py

    with h5py.File(path, "r") as handle:
        settings = json.loads(handle["data"].attrs.get("env_args", "{}"))
    return settings.get("faults"), settings.get("config", {}).get("render_samples"), settings.get("suite")


def check_demo_suite(suite: str | None) -> None:
    """Refuse a ``--demo-suite`` ``spr collect`` cannot record under (``SystemExit`` naming it)."""
    from spr_reference.collect import suite_problem

    if (problem := suite_problem(suite, "--demo-suite")) is not None:
        raise SystemExit(f"recipe: {problem}")


CHUNK_SEEDS = 1000
"""Chunk ``k`` of a task draws its fresh states from seeds ``--seed + k * CHUNK_SEEDS`` on."""


def chunk_sizes(demos: int, size: int) -> list[int]:
    """Demos per collection chunk: ``size`` each, the remainder joining the last.

    >>> chunk_sizes(55, 15), chunk_sizes(30, 15), chunk_sizes(6, 15)
    ([15, 15, 25], [15, 15], [6])
    """
    if demos < 1 or not 1 <= size <= CHUNK_SEEDS:
        raise SystemExit(
            f"recipe: demos must be >= 1 and --chunk-demos in [1, {CHUNK_SEEDS}], actual: {demos}, {size}"
        )
    n = max(1, demos // size)
    return [size] * (n - 1) + [demos - size * (n - 1)]


def demos_per_task(text: str, tasks: list[str]) -> list[int]:
    """``--demos``: one count for every task (``30``) or one per task (``55,30,...``).

    >>> demos_per_task("30", ["a", "b"]), demos_per_task("5,7", ["a", "b"])
    ([30, 30], [5, 7])
    """
    try:
        counts = [int(part) for part in text.split(",")]
    except ValueError:
        raise SystemExit(
            f"recipe: --demos must be an integer or a comma list of integers, actual value: {text!r}"
        ) from None
    if len(counts) == 1:
        counts *= len(tasks)
    if len(counts) != len(tasks) or min(counts) < 1:
        raise SystemExit(
            f"recipe: --demos needs one count >= 1, or one per task ({len(tasks)}), actual value: {text!r}"
        )
    return counts


def demo_chunks(tasks: list[str], args: argparse.Namespace) -> list[tuple[str, int, int]]:
    """``(task, chunk, demos)`` in collection order: every task's first chunk, then the second, ..."""
    per_task = [chunk_sizes(n, args.chunk_demos) for n in demos_per_task(str(args.demos), tasks)]
    rounds = max(len(sizes) for sizes in per_task)
    return [
        (task, k, sizes[k])
        for k in range(rounds)
        for task, sizes in zip(tasks, per_task, strict=True)
        if k < len(sizes)
    ]


def demo_file(out: Path, task: str, chunk: int) -> Path:
    """Where chunk ``chunk`` of ``task``'s demos goes."""
    return out / "demos" / f"{task.replace('/', '_')}_c{chunk}.hdf5"


def collect(tasks: list[str], out: Path, args: argparse.Namespace) -> None:
    """Collect every task's demos in chunks (a file each, written when its demos are done, so a
    stopped run keeps its finished chunks), ``args.jobs`` chunks at a time.

    Raises:
        SystemExit: a collector failed, or a demo file from an earlier run has other fault or
            multisample settings.
    """
    (out / "demos").mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "LP_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}  # one core per collector
    wanted = (fault_settings(args), args.render_samples)
    pending = []
    for task, k, n in demo_chunks(tasks, args):
        path = demo_file(out, task, k)
        if not path.is_file():
            pending.append((task, k, n))
            continue
        *found, under = _recorded(path)
        if tuple(found) != wanted:
            raise SystemExit(
                f"recipe: {path} was collected with faults {found[0]} and render_samples {found[1]}, not "
                f"{wanted[0]} and {wanted[1]}; use another --out or the same --faults/--fault-every/config"
            )
        if under != args.demo_suite:
            raise SystemExit(
                f"recipe: {path} was collected under suite {under}, not {args.demo_suite}; "
                "use another --out or the same --demo-suite"
            )
    running: list[subprocess.Popen[bytes]] = []
    while pending or running:
        while pending and len(running) < args.jobs:
            task, k, n = pending.pop(0)
            cmd = _spr("collect", "--task", task, "--episodes", str(n), "--image-size", str(args.image_size),
                       "--init-states", "random", "--start-state", str(args.seed + k * CHUNK_SEEDS),
                       "--out", str(demo_file(out, task, k)), "--quiet")  # fmt: skip
            if args.wrist:
                cmd.append("--wrist")
            if args.render_samples is not None:
                cmd += ["--render-samples", str(args.render_samples)]
            if args.faults is not None:
                cmd += ["--faults", args.faults, "--fault-every", str(args.fault_every or 1)]
            if args.demo_suite is not None:
                cmd += ["--suite", args.demo_suite]
            _log(f"collect {task} chunk {k} ({n} demos)")
            running.append(subprocess.Popen(cmd, env=env))
        time.sleep(2)
        for proc in [p for p in running if p.poll() is not None]:
            running.remove(proc)
            if proc.returncode:
                raise SystemExit(f"collection failed ({proc.args}), exit {proc.returncode}")


def curate(tasks: list[str], out: Path, args: argparse.Namespace) -> list[Path]:
    """Curate every demo chunk (``spr curate`` resumes a partial folder); returns the folders."""
    folders = []
    for task, k, _ in demo_chunks(tasks, args):
        path = demo_file(out, task, k)
        folder = out / "records" / path.stem
        done = folder / ".recipe-complete"
        if not done.is_file():
            _run(_spr("curate", str(path), str(folder), "--quiet"))
            done.write_text("")
        folders.append(folder)
    return folders


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("suite", choices=sorted(SUITES))
    parser.add_argument(
        "--demos", default="30", help="demos per task: one count (default 30) or one per task (55,30,...)"
    )
    parser.add_argument(
        "--chunk-demos",
        type=int,
        default=15,
        help="demos per collected file (default 15; the remainder joins the last)",
    )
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
    parser.add_argument(
        "--demo-suite",
        default=None,
        metavar="NAME",
        help="perturbed demos: spr collect --suite (e.g. robot-init)",
    )
    parser.add_argument("--episodes", type=int, default=50, help="evaluation states per task (default 50)")
    parser.add_argument("--workers", type=int, default=2, help="evaluation workers (default 2)")
    parser.add_argument(
        "--variant",
        choices=sorted(EVAL_POLICIES),
        default="full",
        help="model variant (default full; baseline, no_rewind: the ablations, same demos)",
    )
    parser.add_argument(
        "--stop-after", choices=("collect", "curate", "train", "export", "eval"), default="eval"
    )
    args = parser.parse_args()
    tasks = SUITES[args.suite]
    out = args.out or Path("runs") / f"recipe-{args.suite}"
    config = args.config or default_config(args.suite)
    fault_settings(args)  # bad values stop the recipe before anything runs
    check_demo_suite(args.demo_suite)
    demo_chunks(tasks, args)
    from spr_reference.model.config import load_train_config

    args.render_samples = load_train_config(config).model.render_samples  # frames as the model is trained on
    collect(tasks, out, args)
    if args.stop_after == "collect":
        return
    work = out
    folders = curate(tasks, out, args)
    if args.stop_after == "curate":
        return
    suffix = "" if args.variant == "full" else f"-{args.variant}"
    train = work / f"train{suffix}"
    _run(_spr("train", "--data", *map(str, folders), "--config", str(config), "--variant", args.variant,
              "--out", str(train)))  # fmt: skip
    if args.stop_after == "train":
        return
    from spr_reference.model.checkpoint_files import checkpoint_filename

    exported = work / "checkpoints" / checkpoint_filename(args.suite, args.variant)
    if not exported.is_file():
        from spr_reference.model import export_checkpoint

        exported.parent.mkdir(parents=True, exist_ok=True)
        export_checkpoint(train / "model.safetensors", exported)
        _log(f"exported {exported}")
    if args.stop_after == "export":
        return
    _run(_spr("eval", "--tasks", ",".join(tasks), "--suite", "nominal", "--policies",
              EVAL_POLICIES[args.variant], "--episodes", str(args.episodes), "--workers", str(args.workers),
              "--checkpoints", str(exported.parent), "--out", str(work / f"eval{suffix}"),
              "--quiet"))  # fmt: skip


if __name__ == "__main__":
    main()
