"""``spr demo``: one episode with an injected failure, the monitor detecting it, the rewind, the recovery.

By default it runs the shipped ``lift`` checkpoint (``spr_reference/model/checkpoints/lift.safetensors``)
on the ``lift`` task, initial state 0, with the gripper forced open 3 steps after the grasp for
25 steps (the cube is dropped while being lifted; ``DropObject`` of the harness). The monitor
(preset ``paper``) sees the remaining-subtask count rise back from 1 to 2, starts a rewind
(``return to initial position`` for 3 queries), and the policy picks the cube up again. The same
episode is then run without the monitor for comparison. When no checkpoint is shipped (or with
``--policy expert``) the scripted expert is the policy, on ``stack`` with the red cube dropped in
transport (the expert re-plans so fast after a drop on ``lift`` that the count is back before the
monitor's confirmation window fills); the output says which policy ran.

Writes ``<out>/demo.rrd`` (rerun), ``<out>/demo.gif`` and ``<out>/demo.mp4`` (annotated; the MP4
when imageio-ffmpeg is installed), ``<out>/frame_*.png`` (the frames at the fault, the rewind and
the end), ``<out>/demo_log.jsonl`` (per-query log for
``progress-monitor replay``) and ``<out>/report.json``; prints a short report. While it runs
(about a minute or two on a CPU) it logs each stage and every 50 control steps to stderr
(``--quiet``: none of that).

The scenario (task, initial state, fault timing) was chosen to show a rewind that helps; the
report says so, and points to the measured tables of ``docs/results.md``, where the monitor does
not always help.

``--task libero_object/2`` runs the LIBERO-Object scenario instead: the shipped LIBERO-Object
checkpoint (wrist camera) on held-out initial state 41, the salad dressing dropped 3 steps after
the grasp; the count rises back, the rewind runs and the policy grasps again and succeeds, while
the same episode without the monitor fails. ``--task libero_object/1`` runs the rewind driven
home: on held-out state 42 the arm is pushed at step 20, the gripper closes next to the cream
cheese on nothing, the ``empty_grasp`` detector fires on the finger distance, the pose controller
drives the arm back to its start pose while the policy keeps planning, and from there the policy
grasps and succeeds; without the monitor it never grasps. Any other ``libero_object/N`` runs the
same drop as ``libero_object/2`` on state 41, a scenario nobody chose (the report says so). The
scenarios are in :mod:`spr_reference.demo_scenarios`.

``--monitor-config CFG`` runs any :class:`~progress_monitor.MonitorConfig` instead of the
scenario's (the ``paper`` preset, or for ``libero_object/1`` the calibrated
``demo_configs/libero_object_home.json``): a JSON file (e.g. the output of ``progress-monitor calibrate``)
or ``preset:NAME``.

Example::

    spr demo --out demo_out
    spr demo --task libero_object/2 --out demo_libero
    spr demo --task libero_object/1 --out demo_home
    spr demo --out demo_cal --monitor-config cfg.json
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from pathlib import Path
from typing import Any, Final

from progress_monitor import REWIND_INSTRUCTION
from progress_monitor.atomic import atomic_path, atomic_write
from spr_reference.demo_scenarios import (
    CHECKPOINT_DEMO,
    EXPERT_DEMO,
    LIBERO_OBJECT_DEMO,
    LIBERO_OBJECT_PUSH_DEMO,
    DemoSetup,
    choose_policy,
    demo_checkpoint,
)

__all__ = [
    "CHECKPOINT_DEMO",
    "EXPERT_DEMO",
    "LIBERO_OBJECT_DEMO",
    "LIBERO_OBJECT_PUSH_DEMO",
    "DemoSetup",
    "add_demo_parser",
    "format_report",
    "run_demo",
]

_log = logging.getLogger("spr.demo")


def _build(kind: str, setup: DemoSetup, rewind_instruction: str) -> tuple[Any, Any, str]:
    from spr_reference.expert import ExpertConfig, ScriptedExpert
    from spr_reference.model.checkpoint_files import checkpoint_model_config
    from spr_reference.sim import EnvConfig, make_env

    path = demo_checkpoint(setup.task)
    model = checkpoint_model_config(path) if kind == "checkpoint" else {}
    # same scene in every process; the wrist camera when the model reads it, its frames rendered as
    # its training frames were (as spr eval does)
    config = EnvConfig(
        image_size=setup.image_size,
        wrist=bool(model.get("wrist", False)),
        render_samples=model.get("render_samples"),
    )
    env = make_env(setup.task, config)
    if kind == "expert":
        return (
            env,
            ScriptedExpert(env, ExpertConfig(chunk_size=8)),
            "the scripted expert (no checkpoint used)",
        )
    from spr_reference.model import SPRPolicy

    policy: Any = SPRPolicy.from_checkpoint(path, threads=1)
    used = f"the shipped SPR checkpoint {path.name}"
    if setup.home_rewind:
        from spr_reference.expert.home import HomeRewind

        policy = HomeRewind(policy, env, rewind_instruction=rewind_instruction)
        used += ", rewinds driven to the start pose by a pose controller"
    return env, policy, used


def _save_pngs(result: Any, capture: Any, out: Path) -> list[Path]:
    import imageio.v2 as imageio

    from spr_reference.viz.annotate import annotate_frame
    from spr_reference.viz.timeline import episode_events, episode_frames

    frames = episode_frames(result, capture)
    marks = {e.kind: e.step for e in reversed(episode_events(result))}
    wanted = {"fault": marks.get("fault"), "rewind": marks.get("rewind_start"), "end": result.steps}
    paths = []
    for name, step in wanted.items():
        if step is None or not frames:
            continue
        image, info = min(
            frames, key=lambda f: (abs(f[1].step - step - (4 if name != "end" else 0)), f[1].step)
        )
        path = out / f"frame_{name}.png"
        with atomic_path(path) as tmp:
            imageio.imwrite(tmp, annotate_frame(image, info), format="PNG")
        paths.append(path)
    return paths


RESULTS_NOTE: Final = (
    "this scenario was chosen to show a rewind that helps; over many episodes the monitor does "
    "not always help: see the measured tables in docs/results.md (success with and without the "
    "monitor, episodes rescued and lost by a rewind)"
)
"""What the printed report says about how representative the demo is."""

UNCHOSEN_NOTE: Final = (
    "this scenario was not chosen (no demo was searched for this task): the rewind may not help "
    "here; see the measured tables in docs/results.md"
)
"""The note of a scenario nobody chose (``--task libero_object/N`` other than the chosen one)."""

PROGRESS_EVERY: Final = 50
"""Control steps between two progress lines of an episode."""


class _StepProgress:
    """Runner hook: one log line every :data:`PROGRESS_EVERY` control steps (by step, not time)."""

    def __init__(self, label: str, limit: int) -> None:
        self.label, self.limit = label, limit

    def __call__(self, env: Any, observation: Any, action: Any) -> None:
        step = int(observation.step)
        if step and step % PROGRESS_EVERY == 0:
            _log.info("%s: step %d (limit %d)", self.label, step, self.limit)


def _summary(result: Any) -> dict[str, Any]:
    from spr_reference.viz.timeline import episode_events

    return {
        "success": result.success,
        "success_step": result.success_step,
        "steps": result.steps,
        "rewinds": result.rewinds,
        "queries": len(result.queries),
        "counts": [None if q.plan is None else q.plan.count for q in result.queries],
        "instructions": [q.instruction for q in result.queries],
        "events": [e.text for e in episode_events(result)],
        "wall_time_s": round(result.wall_time, 2),
    }


def run_demo(
    out: str | Path = "demo_out",
    *,
    policy: str = "auto",
    compare: bool = True,
    every: int = 2,
    monitor_config: str | None = None,
    task: str | None = None,
) -> dict[str, Any]:
    """Run the demo and write its files into ``out``; returns the report (also ``report.json``).

    Args:
        out: output folder.
        policy: ``"auto"`` (shipped checkpoint if any, else the expert), ``"spr"`` or ``"expert"``.
        compare: also run the same episode without the monitor.
        every: render a video frame every ``every`` steps (besides the query images).
        monitor_config: the monitor's config: a MonitorConfig JSON file or ``preset:NAME``
            (default: the scenario's: ``preset:paper``, for ``libero_object/1`` its calibrated file).
        task: the scenario's task (see :mod:`spr_reference.demo_scenarios`; default ``lift``).

    Raises:
        ConfigError: ``monitor_config`` cannot be read.
        ValueError: an unknown ``task``.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    from progress_monitor import ProgressMonitor
    from progress_monitor.cli import config_argument

    kind, setup = choose_policy(policy, task)
    monitor_config = setup.monitor_config if monitor_config is None else monitor_config
    config = config_argument(monitor_config)
    described = (
        f"preset '{monitor_config.removeprefix('preset:')}'"
        if monitor_config.startswith("preset:")
        else f"config {monitor_config}"
    )
    from spr_reference.eval.episode import write_episode_log
    from spr_reference.loop import run_episode
    from spr_reference.viz import FrameCapture, save_rerun, save_video

    start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _log.info("building the %s scene and loading the policy", setup.task)
    env, agent, used = _build(kind, setup, config.rewind.instruction)
    fault = setup.fault()
    kwargs: dict[str, Any] = {
        "init_state": setup.init_state,
        "max_steps": setup.max_steps,
        "faults": [fault],
        "seed": setup.seed,
    }
    capture = FrameCapture(every=every)
    _log.info("episode with the monitor (%s): up to %d steps", used, setup.max_steps)
    hooks = [capture, _StepProgress("with the monitor", setup.max_steps)]
    result = run_episode(env, agent, ProgressMonitor(config), hooks=hooks, **kwargs)
    if result.steps not in capture.frames:  # the last frame, so the video ends on the outcome
        capture(env, env.observe(render=True), None)
    _log.info("writing the rerun recording, the GIF and the MP4 (%d frames)", len(capture.frames))
    rrd = save_rerun(result, capture, out / "demo.rrd", title=f"task {setup.task}, policy: {used}")
    videos = [save_video(result, capture, out / "demo.gif", fps=6)]
    try:
        videos.append(save_video(result, capture, out / "demo.mp4", fps=6))
    except ImportError as err:  # imageio-ffmpeg missing: the GIF is enough
        _log.warning("no MP4: %s", err)
    pngs = _save_pngs(result, capture, out)
    log = write_episode_log(
        out / "demo_log.jsonl",
        f"demo-{setup.task}-{setup.init_state}",
        env.instruction,
        result,
        meta={"demo": setup.__dict__, "policy": used, "monitor": monitor_config},
        extra={"policy": used, "rewinds": result.rewinds, "faults": [list(f) for f in result.faults]},
    )
    report: dict[str, Any] = {
        "policy": used,
        "task": setup.task,
        "instruction": env.instruction,
        "init_state": setup.init_state,
        "failure": setup.story,
        "chosen": setup.chosen,
        "fault": fault.model_dump(mode="json"),
        "monitor": f"ProgressMonitor {described}",
        "monitor_config": config.model_dump(mode="json"),
        "with_monitor": _summary(result),
        "files": [str(p) for p in (rrd, *videos, log, *pngs, out / "report.json")],
    }
    if compare:
        _log.info("the same episode without the monitor, for comparison")
        hooks = [_StepProgress("without the monitor", setup.max_steps)]
        report["without_monitor"] = _summary(run_episode(env, agent, None, hooks=hooks, **kwargs))
    env.close()
    report["total_time_s"] = round(time.perf_counter() - start, 1)
    atomic_write(out / "report.json", json.dumps(report, indent=2))
    return report


def _outcome(summary: dict[str, Any]) -> str:
    if summary["success"]:
        return f"SUCCESS at step {summary['success_step']}"
    return f"FAILED after {summary['steps']} steps"


def _fault_text(fault: dict[str, Any]) -> str:
    """The fault spec in a few words (a drop: its trigger and how long the gripper stays open)."""
    trigger = fault["trigger"]
    if fault.get("kind", "drop_object") == "drop_object":
        return f"DropObject on={trigger['on']!r}, delay {trigger['delay']}, {fault['duration']} steps open"
    when = f"at step {trigger['at_step']}" if trigger.get("at_step") is not None else f"on {trigger['on']!r}"
    params = ", ".join(f"{k} {v}" for k, v in fault.items() if k not in ("kind", "trigger"))
    return f"{fault['kind']} {when}" + (f", {params}" if params else "")


def format_report(report: dict[str, Any]) -> str:
    """The short human-readable report printed by ``spr demo``."""
    w = report["with_monitor"]
    monitor = report.get("monitor", "ProgressMonitor preset 'paper'").removeprefix("ProgressMonitor ")
    counts = "".join(
        "R" if i == REWIND_INSTRUCTION else str(c)
        for c, i in zip(w["counts"], w["instructions"], strict=True)
    )
    fault = report["fault"]
    lines = [
        f"SPR demo: task {report['task']!r} ({report['instruction']!r}), "
        f"initial state {report['init_state']}",
        f"policy: {report['policy']}",
        f"injected failure: {report['failure']} ({_fault_text(fault)})",
        f"with the progress monitor ({monitor}):",
        *(f"  - {e}" for e in w["events"]),
        f"  remaining count per query: {counts}  (R = a query under the rewind instruction)",
        f"  outcome: {_outcome(w)}, {w['rewinds']} rewind(s)",
    ]
    if "without_monitor" in report:
        lines.append(f"same episode without the monitor: {_outcome(report['without_monitor'])}")
    lines += [
        f"note: {RESULTS_NOTE if report.get('chosen', True) else UNCHOSEN_NOTE}",
        f"wrote: {', '.join(report['files'])}",
        f"total time {report['total_time_s']} s",
    ]
    return "\n".join(lines)


def _run(args: argparse.Namespace) -> int:
    from progress_monitor import ConfigError

    if args.quiet:
        _log.setLevel(logging.WARNING)
    try:
        report = run_demo(
            args.out,
            policy=args.policy,
            compare=not args.no_compare,
            every=args.every,
            monitor_config=args.monitor_config,
            task=args.task,
        )
    except ConfigError as err:
        _log.error("--monitor-config %s: %s", args.monitor_config, err)
        return 2
    except (ValueError, FileNotFoundError, ImportError) as err:
        _log.error("%s", err)
        return 2
    print(format_report(report))
    return 0


def add_demo_parser(commands: Any) -> argparse.ArgumentParser:
    """Register ``spr demo`` on the ``spr`` subcommand parser."""
    p: argparse.ArgumentParser = commands.add_parser(
        "demo", help="one episode: injected fault, detection, rewind, recovery"
    )
    p.add_argument("--out", type=Path, default=Path("demo_out"), help="output folder (default demo_out/)")
    p.add_argument(
        "--policy",
        choices=("auto", "spr", "expert"),
        default="auto",
        help="auto: the shipped checkpoint if present, else the scripted expert",
    )
    p.add_argument("--no-compare", action="store_true", help="skip the run without the monitor")
    p.add_argument(
        "--task",
        default=None,
        help=f"the scenario: lift (default), {LIBERO_OBJECT_PUSH_DEMO.task} (LIBERO-Object, a pushed arm "
        f"closes on nothing, the rewind driven home) or {LIBERO_OBJECT_DEMO.task} (LIBERO-Object, a drop); "
        f"any other libero_object/N runs the drop on initial state {LIBERO_OBJECT_DEMO.init_state} "
        "(not chosen)",
    )
    p.add_argument(
        "--monitor-config",
        default=None,
        metavar="CFG",
        help="the monitor's MonitorConfig: a JSON file (e.g. from progress-monitor calibrate) or "
        "preset:NAME (default: the scenario's, preset:paper; libero_object/1: its calibrated config)",
    )
    p.add_argument("--every", type=int, default=2, help="video frame every N steps (default 2)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(handler=_run)
    return p
