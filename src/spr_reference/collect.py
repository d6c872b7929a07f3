"""``spr collect``: record scripted-expert demonstrations to an HDF5 demo file.

Policy images are 128 px by default, so that the output chains into ``spr curate`` and
``spr train``::

    spr collect --task libero_object/0 --episodes 50 --out demos.hdf5 [--image-size 128] [--depth] [--wrist]
                [--faults drop-lifted,drop,knock --fault-every 3] [--suite robot-init]

Episodes start from fresh states of the task's placement sampler by default (never the
benchmark's fixed evaluation states); failed episodes are dropped unless ``--keep-failed``.

Recovery demos (``--faults``): episode number ``n`` (``--start-state`` + the episode's index: its
seed, or its unwrapped fixed-state index) gets a named fault
(:mod:`spr_reference.conditions.fault_kinds`) when ``n % K == 0`` (``--fault-every K``, default 1),
the kinds taken in turn (:class:`~spr_reference.conditions.fault_kinds.FaultSchedule`); the fault's
random draws (a knock's direction) are seeded by ``n``. The expert re-plans from the world state,
so a kept demo shows the recovery; it records the fault in its ``fault`` attribute
(:mod:`spr_reference.demos.format`).

Perturbed demos (``--suite``): every episode runs under one of ``spr eval``'s perturbation suites
(:mod:`spr_reference.eval.suites`: ``robot-init``, ``layout``, ``texture``, ``language``...), seeded
by the episode's number ``n`` as above, so demos can cover the conditions a model is later tested
on. The expert reads the simulator's state, so it succeeds under all of them. The suite is recorded
in the file's settings (``suite``), and a paraphrase is each demo's ``instruction``.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from spr_reference.eval.suites import SUITES, suite_setup

if TYPE_CHECKING:
    from spr_reference.conditions.fault_kinds import FaultSchedule
    from spr_reference.conditions.faults import FaultSpec
    from spr_reference.demos import DemoRecorder
    from spr_reference.expert import ScriptedExpert
    from spr_reference.loop import EpisodeResult
    from spr_reference.sim.env import SimEnv

__all__ = ["COLLECT_SUITES", "add_collect_parser", "fault_schedule", "suite_problem"]

COLLECT_SUITES = tuple(name for name in SUITES if name not in ("nominal", "faults", "drop"))
"""The ``spr eval`` suites ``spr collect --suite`` can record demos under (faults: ``--faults``)."""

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


def fault_schedule(faults: str | None, every: int | None) -> FaultSchedule | None:
    """The schedule of ``--faults KINDS --fault-every K`` (``None`` without ``--faults``).

    Raises:
        ValueError: a message naming the flag and its value (an unknown or empty kind, ``K < 1``,
            ``--fault-every`` without ``--faults``).
    """
    from spr_reference.conditions.fault_kinds import FaultSchedule

    if every is not None and every < 1:
        raise ValueError(f"--fault-every must be >= 1, actual value: {every}")
    if faults is None:
        if every is not None:
            raise ValueError(f"--fault-every needs --faults (the fault kinds), actual value: {every}")
        return None
    try:
        return FaultSchedule.parse(faults, 1 if every is None else every)
    except ValueError as err:
        raise ValueError(f"--faults {faults!r}: {err}") from None


def _fault_record(
    kind: str, spec: FaultSpec, obj: str | None, fired: tuple[tuple[str, int], ...], positions: list[Any]
) -> dict[str, Any]:
    """A demo's ``fault`` attribute: the fault's name and spec, its object, the step it fired and
    the object's position at that step (``positions[k]``: before action ``k``)."""
    step = fired[0][1] if fired else None
    position = positions[step] if step is not None and step < len(positions) else None
    return {
        "kind": kind,
        "spec": spec.model_dump(mode="json"),
        "object": obj,
        "step": step,
        "position": None if position is None else [round(float(v), 6) for v in position],
    }


class _ObjectTrack:
    """A runner hook keeping one object's world position after the reset and after every step."""

    def __init__(self, obj: str | None) -> None:
        self.obj = obj
        self.positions: list[Any] = []

    def __call__(self, env: SimEnv, observation: Any, action: Any) -> None:
        if self.obj is not None:
            self.positions.append(env.object_pose(self.obj).pos.copy())


def _run(
    env: SimEnv,
    expert: ScriptedExpert,
    recorder: DemoRecorder,
    start: Any,
    number: int,
    schedule: FaultSchedule | None,
    args: argparse.Namespace,
) -> tuple[EpisodeResult, dict[str, Any] | None]:
    """Run episode number ``number`` (with its scheduled fault); its result and ``fault`` attribute."""
    from spr_reference.conditions.fault_kinds import named_fault
    from spr_reference.loop import run_episode

    kind = None if schedule is None else schedule.kind_for(number)
    if kind is None:
        result = run_episode(
            env, expert, init_state=start, render=False, max_steps=args.max_steps, hooks=[recorder]
        )
        return result, None
    spec = named_fault(kind)
    track = _ObjectTrack(spec.trigger.obj or (env.goals[0].obj if env.goals else None))
    result = run_episode(
        env,
        expert,
        init_state=start,
        render=False,
        max_steps=args.max_steps,
        hooks=[recorder, track],
        faults=(spec,),
        seed=number,
    )
    return result, _fault_record(kind, spec, track.obj, result.faults, track.positions)


def suite_problem(suite: str | None, flag: str = "--suite") -> str | None:
    """Why ``spr collect`` cannot record under ``suite`` (a message naming ``flag``), else ``None``."""
    if suite is None or suite in COLLECT_SUITES:
        return None
    return f"{flag} must be one of {', '.join(COLLECT_SUITES)}, actual value: {suite!r}"


def _suite_perturbations(suite: str, task: str, number: int) -> Any:
    """The perturbations of episode number ``number`` under ``suite``, seeded by ``number``."""
    return suite_setup(suite, task, episode=number, seed=number).perturbations


def _collect(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from progress_monitor.atomic import remove_stale_temps
    from spr_reference.demos import DemoRecorder, DemoWriter
    from spr_reference.expert import ExpertConfig, ScriptedExpert
    from spr_reference.sim import EnvConfig, make_env
    from spr_reference.sim.observation import check_render_samples

    for flag in ("depth", "wrist"):
        if getattr(args, flag) and args.image_size < 1:
            _log.error(
                "--%s needs --image-size > 0 (the policy image size), actual value: %s", flag, args.image_size
            )
            return 2
    try:
        schedule = fault_schedule(args.faults, args.fault_every)
    except ValueError as err:
        _log.error("%s", err)
        return 2
    problem = _collect_target_problem(args.out, args.overwrite)
    if problem is not None:
        _log.error("%s", problem)
        return 2
    for stale in remove_stale_temps(args.out.parent):
        _log.info("removed %s (left by an interrupted run)", stale)
    try:
        check_render_samples(args.render_samples)
    except ValueError as err:
        _log.error("--render-samples: %s", err)
        return 2
    if (problem := suite_problem(args.suite)) is not None:
        _log.error("%s", problem)
        return 2
    config = EnvConfig(image_size=args.image_size or 128, render_samples=args.render_samples)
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
    if schedule is not None:
        settings["faults"] = schedule.settings()
    if args.suite is not None:
        settings["suite"] = args.suite
    with DemoWriter(args.out, task=env.task.name, instruction=env.instruction, env_args=settings) as writer:
        bar = tqdm(range(args.episodes), desc=f"collect {env.task.name}", unit="ep", disable=args.quiet)
        for episode in bar:
            seed = args.start_state + episode if args.init_states == "random" else None
            state = -1 if seed is not None else (args.start_state + episode) % n_states
            start = env.sample_init_state(seed) if seed is not None else state
            number = args.start_state + episode
            if args.suite is not None:
                env.set_perturbations(_suite_perturbations(args.suite, env.task.name, number))
            result, fault = _run(env, expert, recorder, start, number, schedule, args)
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
                    fault=fault,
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
                        fault=fault,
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
    collect.add_argument(
        "--render-samples",
        type=int,
        default=None,
        metavar="N",
        help="multisamples of the recorded frames (default: the scene's own, 4; 0: no anti-aliasing, "
        "cheaper frames); recorded in the file, and a model trained on it is evaluated with the same",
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
    collect.add_argument(
        "--faults",
        default=None,
        metavar="KINDS",
        help="recovery demos: inject these named faults (comma list of drop, drop-lifted, knock, push, "
        "block), taken in turn by the faulted episodes",
    )
    collect.add_argument(
        "--fault-every",
        type=int,
        default=None,
        metavar="K",
        help="with --faults: episode number n (--start-state + index) gets a fault when n %% K == 0 "
        "(default 1: every episode)",
    )
    collect.add_argument(
        "--suite",
        default=None,
        metavar="NAME",
        help="perturbed demos: run every episode under this `spr eval` suite, seeded by the episode's "
        f"number ({', '.join(COLLECT_SUITES)})",
    )
    collect.add_argument("--quiet", action="store_true", help="no progress bar")
    collect.set_defaults(handler=_collect)
    return collect
