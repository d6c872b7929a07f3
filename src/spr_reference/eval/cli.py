"""``spr eval``: the command-line front of :func:`spr_reference.eval.evaluate`.

Example::

    spr eval --tasks lift,stack,libero_object --suite nominal,camera,faults \
        --policies baseline,no-rewind,spr --episodes 50 --out results/

    # any MonitorConfig (e.g. the output of progress-monitor calibrate), named by a policy modifier
    spr eval --tasks libero_object --suite nominal,drop --monitor-config calibrated=cfg.json \
        --policies spr+no-monitor,spr+paper,spr+calibrated --out results/
"""

from __future__ import annotations

import argparse
import logging
import re
import shlex
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_eval_parser", "parse_monitor_configs"]

_log = logging.getLogger("spr.eval")


def _split(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def parse_monitor_configs(items: list[str]) -> dict[str, Any]:
    """``[NAME=]CFG`` items (``CFG``: a MonitorConfig JSON file or ``preset:NAME``) -> name -> config.

    ``NAME`` defaults to the file's stem (or the preset's name).

    Raises:
        ValueError: a bad name, a duplicate, or a config that cannot be read (the message says which).
    """
    from progress_monitor import ConfigError
    from progress_monitor.cli import config_argument
    from spr_reference.eval.policies import BASE_POLICIES, HOME_MODIFIER, MODIFIERS, RETRY_MODIFIERS

    out: dict[str, Any] = {}
    reserved = {*MODIFIERS, *RETRY_MODIFIERS, HOME_MODIFIER, *BASE_POLICIES}
    for item in items:
        name, sep, spec = item.partition("=")
        if not sep:
            spec = item
            name = item.removeprefix("preset:") if item.startswith("preset:") else Path(item).stem
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", name) or name in reserved:
            raise ValueError(
                f"--monitor-config {item!r}: the name {name!r} must be letters, digits, '_', '.' or '-' "
                f"and not a policy name or modifier ({', '.join(sorted(reserved))})"
            )
        if name in out:
            raise ValueError(f"--monitor-config {item!r}: the name {name!r} is given twice")
        try:
            out[name] = config_argument(spec)
        except ConfigError as err:
            raise ValueError(f"--monitor-config {item!r}: {err}") from None
    return out


def _run(args: argparse.Namespace) -> int:
    from spr_reference.eval.policies import PolicyUnavailableError
    from spr_reference.eval.run import EvalConfig, evaluate

    try:
        monitor_configs = parse_monitor_configs(args.monitor_config)
    except ValueError as err:
        _log.error("%s", err)
        return 2
    config = EvalConfig(
        tasks=_split(args.tasks),
        suites=_split(args.suite),
        policies=_split(args.policies),
        episodes=args.episodes,
        first_episode=args.first_episode,
        out=args.out,
        seed=args.seed,
        max_steps=args.max_steps,
        steps_factor=args.steps_factor,
        image_size=args.image_size,
        checkpoints=None if args.checkpoints is None else str(args.checkpoints),
        preset=args.preset,
        init_states=args.init_states,
        monitor_configs=monitor_configs,
        render_samples=args.render_samples,
        backend=args.backend,
        workers=args.workers,
        ray_address=args.ray_address,
        skip_unavailable=args.skip_unavailable,
        retry_crashed=args.retry_crashed,
        progress=not args.quiet,
    )
    if args.dry_run:
        from spr_reference.eval.resume import resumable_records
        from spr_reference.eval.run import load_records, plan_jobs

        try:
            jobs = plan_jobs(config)
            recorded = resumable_records(
                jobs,
                load_records(config.out),
                config.out,
                retry_crashed=config.retry_crashed,
                report_only=args.report_only,
            )  # a folder holding another run's rows is refused here as it would be by the run
        except (PolicyUnavailableError, ValueError) as err:
            _log.error("%s", err)
            return 2
        cells = sorted({(j.task, j.suite, j.policy) for j in jobs})
        print(f"{len(jobs)} episodes in {len(cells)} cells")
        if recorded:
            print(f"{len(recorded)} already recorded in {config.out}")
        for line in config.skipped:
            print(f"skipped: {line}")
        return 0
    command = "spr " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["eval"] else None
    try:
        paths = evaluate(config, command=command, report_only=args.report_only)
    except (PolicyUnavailableError, ValueError, ImportError) as err:
        _log.error("%s", err)
        return 2
    for kind, path in paths.items():
        _log.info("wrote %s: %s", kind, path)
    print(paths["markdown"].read_text(encoding="utf-8"))
    return 0


def add_eval_parser(commands: Any) -> argparse.ArgumentParser:
    """Register ``spr eval`` on the ``spr`` subcommand parser."""
    p: argparse.ArgumentParser = commands.add_parser(
        "eval", help="closed-loop evaluation: success tables, plots, rewind stats"
    )
    p.add_argument(
        "--tasks", required=True, help="comma-separated: lift, stack, libero_object (= all tasks)..."
    )
    p.add_argument("--suite", default="nominal", help="comma-separated suites (default nominal)")
    p.add_argument("--policies", default="spr", help="comma-separated policies (default spr)")
    p.add_argument("--episodes", type=int, default=50, help="episodes per cell (default 50)")
    p.add_argument("--first-episode", type=int, default=0,
                   help="first episode index; episode i starts from initial state i mod 50")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("results"), help="output folder (default results/)")
    p.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    p.add_argument("--max-steps", type=int, default=None, help="step limit (default: the task's x factor)")
    p.add_argument("--steps-factor", type=float, default=1.0, help="multiplies the task's limit (SPR: 2)")
    p.add_argument("--image-size", type=int, default=128, help="policy camera size (default 128)")
    p.add_argument(
        "--render-samples",
        type=int,
        default=None,
        metavar="N",
        help="multisamples of the offscreen frames (default: those the checkpoint was trained on, "
        "its ModelConfig.render_samples, else the scene's own, 4); another value changes the pixels "
        "the policy sees (0: no anti-aliasing, cheaper frames)",
    )
    p.add_argument("--checkpoints", type=Path, default=None, help="checkpoint folder (default: shipped)")
    p.add_argument(
        "--init-states",
        choices=("fixed", "fresh"),
        default="fixed",
        help="fixed (default): the benchmark's 50 states; fresh: states from the task's sampler "
        "(seeds disjoint from every demo's), for calibration runs",
    )
    p.add_argument(
        "--preset",
        default="paper",
        help="monitor preset of monitored policies that name no config (default paper)",
    )
    p.add_argument(
        "--monitor-config",
        action="append",
        default=[],
        metavar="[NAME=]CFG",
        help="a MonitorConfig JSON file (e.g. from progress-monitor calibrate) or preset:NAME, usable as "
        "a policy modifier: --monitor-config cal=cfg.json --policies spr+cal "
        "(repeatable; NAME: the file's stem)",
    )
    p.add_argument("--backend", choices=("process", "serial", "ray"), default="process")
    p.add_argument("--workers", type=int, default=2, help="parallel workers (default 2)")
    p.add_argument("--ray-address", default=None, help="Ray cluster address (default: local)")
    p.add_argument("--skip-unavailable", action="store_true", help="skip cells whose checkpoint is missing")
    p.add_argument("--retry-crashed", action="store_true", help="rerun episodes recorded as crashed")
    p.add_argument("--report-only", action="store_true", help="write the report from recorded episodes")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="only print the planned episodes, skips and episodes already recorded (checked)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_run)
    return p
