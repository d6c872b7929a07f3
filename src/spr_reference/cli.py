"""The ``spr`` command line: ``collect`` (here), ``curate``, ``train``, ``eval`` and ``demo``.

``spr collect`` records scripted-expert demonstrations, with 128 px policy images by default, so
that its output chains into ``spr curate`` and ``spr train``::

    spr collect --task libero_object/0 --episodes 50 --out demos.hdf5 [--image-size 128] [--depth] [--wrist]
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Final

from progress_monitor import install_hint

__all__ = ["main"]

_log = logging.getLogger("spr")


def _collect_target_problem(out: Path, overwrite: bool) -> str | None:
    """Why ``spr collect`` must not write ``out`` (checked before any episode runs), else ``None``."""
    if out.is_dir():
        return f"--out must name a file, actual value: {str(out)!r} is a directory"
    if out.exists() and not overwrite:
        return f"{out} already exists; pass --overwrite to replace it (or choose another --out)"
    if not out.parent.is_dir() and out.parent.exists():
        return f"--out: {str(out.parent)!r} is not a directory"
    return None


def _collect(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from progress_monitor.atomic import remove_stale_temps
    from spr_reference.sim.env import EnvConfig, make_env
    from spr_reference.sim.expert import ExpertConfig, ScriptedExpert
    from spr_reference.sim.recording import DemoRecorder, DemoWriter
    from spr_reference.sim.runner import run_episode

    for flag in ("depth", "wrist"):
        if getattr(args, flag) and args.image_size < 1:
            _log.error(
                "--%s needs --image-size > 0 (the policy image size), actual value: %s", flag, args.image_size
            )
            return 2
    problem = _collect_target_problem(args.out, args.overwrite)
    if problem is not None:
        _log.error("%s", problem)
        return 2
    for stale in remove_stale_temps(args.out.parent):
        _log.info("removed %s (left by an interrupted run)", stale)
    config = EnvConfig(image_size=args.image_size or 128)
    env = make_env(args.task, config)
    expert = ScriptedExpert(env, ExpertConfig(chunk_size=args.chunk))
    recorder = DemoRecorder(image_size=args.image_size, depth=args.depth, wrist=args.wrist)
    n_states = env.num_init_states
    kept = failed = 0
    settings = {
        **env.settings(),
        "expert": expert.config.model_dump(),
        "max_steps": args.max_steps,
        "recording": {"image_size": args.image_size, "depth": args.depth, "wrist": args.wrist},
    }
    with DemoWriter(args.out, task=env.task.name, instruction=env.instruction, env_args=settings) as writer:
        bar = tqdm(range(args.episodes), desc=f"collect {env.task.name}", unit="ep", disable=args.quiet)
        for episode in bar:
            seed = args.start_state + episode if args.init_states == "random" else None
            state = -1 if seed is not None else (args.start_state + episode) % n_states
            start = env.sample_init_state(seed) if seed is not None else state
            result = run_episode(
                env, expert, init_state=start, render=False, max_steps=args.max_steps, hooks=[recorder]
            )
            states, actions, obs = recorder.arrays()
            if result.success:
                kept += 1
                writer.add(
                    states,
                    actions,
                    obs,
                    success=True,
                    init_state=state,
                    instruction=env.instruction,
                    init_seed=seed,
                )
            else:
                failed += 1
                if args.keep_failed:
                    writer.add(
                        states,
                        actions,
                        obs,
                        success=False,
                        init_state=state,
                        instruction=env.instruction,
                        group="failed",
                        init_seed=seed,
                    )
            bar.set_postfix(success=kept, failed=failed)
    env.close()
    _log.info(
        "wrote %d successful demos (%d failed, %s) to %s",
        kept,
        failed,
        "kept under /failed" if args.keep_failed else "dropped",
        args.out,
    )
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spr", description="See-Plan-Rewind reference tools.")
    commands = parser.add_subparsers(dest="command", required=True)
    collect = commands.add_parser("collect", help="record scripted-expert demonstrations to HDF5")
    collect.add_argument("--task", required=True, help="e.g. lift, stack, libero_object/0")
    collect.add_argument("--episodes", type=int, default=50, help="episodes to run (default 50)")
    collect.add_argument("--out", type=Path, required=True, help="output .hdf5 file (written atomically)")
    collect.add_argument("--overwrite", action="store_true", help="replace --out if it exists (else refused)")
    collect.add_argument(
        "--image-size",
        type=int,
        default=128,
        help="record policy images of this size (default 128; 0: none, and then `spr train` cannot "
        "use the demos)",
    )
    collect.add_argument(
        "--depth",
        action="store_true",
        help="also record the policy camera's metric depth (obs/agentview_depth; needs --image-size)",
    )
    collect.add_argument(
        "--wrist",
        action="store_true",
        help="also record the wrist camera at --image-size (obs/eye_in_hand_image)",
    )
    collect.add_argument("--keep-failed", action="store_true", help="keep failed episodes under /failed")
    collect.add_argument("--max-steps", type=int, default=None, help="step limit (default: the task's)")
    collect.add_argument(
        "--init-states",
        choices=("random", "fixed"),
        default="random",
        help="random (default): fresh states from the task's placement sampler, never the benchmark's "
        "fixed evaluation states; fixed: the benchmark's 50 states",
    )
    collect.add_argument(
        "--start-state",
        type=int,
        default=0,
        help="first fixed-state index (--init-states fixed) or first fresh-state seed (random)",
    )
    collect.add_argument("--chunk", type=int, default=1, help="expert actions per query (default 1)")
    collect.add_argument("--quiet", action="store_true", help="no progress bar")
    collect.set_defaults(handler=_collect)
    from spr_reference.curation.cli import add_curate_parser  # spr curate (numpy-only import)

    add_curate_parser(commands)
    from spr_reference.model.cli import add_train_parser  # spr train (torch loads only when it runs)

    add_train_parser(commands)
    from spr_reference.eval.cli import add_eval_parser  # spr eval (the sim loads only when it runs)

    add_eval_parser(commands)
    from spr_reference.demo import add_demo_parser  # spr demo

    add_demo_parser(commands)
    return parser


# The extra that brings each third-party package the subcommands import (pyproject.toml).
_EXTRA_OF: Final = {
    **dict.fromkeys(("numpy", "scipy", "h5py", "mujoco", "robosuite", "libero", "tqdm"), "sim"),
    **dict.fromkeys(("torch", "safetensors"), "model"),
    **dict.fromkeys(("rerun", "imageio", "imageio_ffmpeg", "PIL"), "viz"),
    "ray": "ray",
}


def _missing_extra(err: ModuleNotFoundError) -> str | None:
    """The one-line message for a missing optional dependency, or ``None`` if it is not one."""
    extra = _EXTRA_OF.get((err.name or "").split(".")[0])
    if extra is None:
        return None
    first = "pip install torch==2.13.0 first (CPU build), then " if extra == "model" else ""
    return f"spr: error: {err}: spr needs the {extra!r} extra: {first}{install_hint(extra)}"


def _report_missing(err: ModuleNotFoundError) -> int:
    message = _missing_extra(err)
    if message is None:
        raise err
    print(message, file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``spr`` console script.

    A missing optional dependency (on a core-only install, no numpy: every subcommand, ``--help``
    included) gives one line naming the extra to install, and exit status 2.
    """
    try:
        parser = _parser()
    except ModuleNotFoundError as err:
        return _report_missing(err)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    _log.setLevel(logging.INFO)
    if getattr(args, "episodes", 1) < 1:
        _log.error("--episodes must be >= 1, actual value: %s", args.episodes)
        return 2
    from spr_reference.sim.tasks import UnknownTaskError

    try:
        return int(args.handler(args))
    except UnknownTaskError as err:
        _log.error("%s", err)
        return 2
    except ModuleNotFoundError as err:
        return _report_missing(err)


if __name__ == "__main__":
    sys.exit(main())
