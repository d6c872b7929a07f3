"""``spr collect``: record scripted-expert demonstrations to an HDF5 demo file.

Policy images are 128 px by default, so that the output chains into ``spr curate`` and
``spr train``::

    spr collect --task libero_object/0 --episodes 50 --out demos.hdf5 [--image-size 128] [--depth] [--wrist]

Episodes start from fresh states of the task's placement sampler by default (never the
benchmark's fixed evaluation states); failed episodes are dropped unless ``--keep-failed``.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any

__all__ = ["add_collect_parser"]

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
    from spr_reference.demos import DemoRecorder, DemoWriter
    from spr_reference.expert import ExpertConfig, ScriptedExpert
    from spr_reference.loop import run_episode
    from spr_reference.sim import EnvConfig, make_env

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


def add_collect_parser(commands: Any) -> argparse.ArgumentParser:
    """Register ``spr collect`` on the ``spr`` subcommand parser."""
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
    return collect
