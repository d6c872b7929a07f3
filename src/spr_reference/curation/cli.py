"""The ``spr curate`` subcommand: harness HDF5 demonstrations -> sharded SPR training records.

Example::

    spr curate demos.hdf5 out/ --variant full --chunk 8 --preview 4
    spr curate demos.hdf5 out/ --depth-grid 10 --depth-range 0.3 2.5 [--no-wrist]

Registered in :mod:`spr_reference.cli` by ``add_curate_parser(commands)``.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Any, cast

from spr_reference.curation.curate_steps import build_pipeline, clear_records_folder, settings_of
from spr_reference.curation.depth import DEPTH_FAR, DEPTH_NEAR
from spr_reference.curation.sources.cli import add_source_arguments, run_sources, wants_sources

__all__ = ["add_curate_parser", "build_pipeline", "clear_records_folder", "run_curate"]

_log = logging.getLogger("spr.curate")


def add_curate_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``curate`` subcommand to an ``argparse`` subparsers object."""
    p = subparsers.add_parser("curate", help="turn demonstrations into SPR training records")
    p.add_argument(
        "demos", type=Path, help="demonstrations: a harness, LIBERO or no-noops .hdf5, or a folder"
    )
    p.add_argument("out", type=Path, help="output folder for the record shards")
    p.add_argument(
        "--variant",
        choices=("full", "no-semantics", "baseline"),
        default="full",
        help="full SPR labels; points only; or MolmoAct-style trajectory only (default full)",
    )
    p.add_argument("--chunk", type=int, default=8, help="actions per chunk K (default 8)")
    p.add_argument("--max-points", type=int, default=5, help="most trajectory points (default 5)")
    p.add_argument(
        "--pad",
        choices=("hold", "repeat"),
        default="hold",
        help="chunk padding at the episode end (default hold: zero motion, last gripper command)",
    )
    p.add_argument(
        "--no-text-actions", action="store_true", help="leave the action chunk out of the target text"
    )
    p.add_argument("--min-duration", type=int, default=5, help="frames a gripper state must last (default 5)")
    p.add_argument(
        "--annotations",
        type=Path,
        default=None,
        help="JSON annotation file: segments and descriptions replace the gripper segmentation",
    )
    p.add_argument(
        "--track",
        choices=("exact", "template"),
        default="exact",
        help="grip track: exact projection, or template matching in the images (default exact)",
    )
    p.add_argument(
        "--calibration-demos",
        type=int,
        default=2,
        help="demos whose exact track fits the template locator (default 2)",
    )
    p.add_argument("--median-window", type=int, default=3, help="median filter frames, odd (default 3)")
    p.add_argument("--no-rewind", action="store_true", help="no rewind data")
    p.add_argument(
        "--rewind-gripper",
        choices=("open", "reverse", "hold"),
        default="open",
        help="rewind gripper command: held open, each frame's forward command, or the last forward "
        "command held (default open)",
    )
    p.add_argument(
        "--depth-grid",
        type=int,
        default=10,
        metavar="G",
        help="depth codes: a G x G grid of cell medians, G*G codes per record, when the demos have "
        "depth (spr collect --depth); 0: no depth codes (default 10)",
    )
    p.add_argument(
        "--depth-range",
        type=float,
        nargs=2,
        default=(DEPTH_NEAR, DEPTH_FAR),
        metavar=("NEAR", "FAR"),
        help=f"metres quantised linearly into codes 0..127, clipped (default {DEPTH_NEAR} {DEPTH_FAR})",
    )
    p.add_argument("--no-wrist", action="store_true", help="leave the demos' wrist frames out of the records")
    p.add_argument("--demos-per-shard", type=int, default=8, help="demos per shard (default 8)")
    p.add_argument("--include-failed", action="store_true", help="also curate demos under /failed")
    p.add_argument(
        "--skip-bad-demos",
        action="store_true",
        help="leave out demos that cannot be curated (logged, listed in the manifest) instead of failing",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the records in OUT (only an spr-records folder, never one holding the input; "
        "deleted once the input has been read)",
    )
    p.add_argument(
        "--preview", type=int, default=0, metavar="N", help="also write N PNG previews to OUT/preview"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_source_arguments(p)
    p.set_defaults(handler=run_curate)
    return cast(argparse.ArgumentParser, p)


def run_curate(args: argparse.Namespace) -> int:
    """Run ``spr curate``; returns the exit status (errors are logged, naming demo and frame)."""
    from spr_reference.curation.errors import CurationError
    from spr_reference.curation.hdf5 import read_hdf5_episodes
    from spr_reference.curation.preview import write_previews
    from spr_reference.curation.records import RecordDataset, write_records
    from spr_reference.demos.recording import DemoFileError

    try:
        if wants_sources(args):  # LIBERO, no-noops or LeRobot input, or SPRVLA output
            return run_sources(args)
        episodes = read_hdf5_episodes(args.demos, include_failed=args.include_failed)
        if episodes and all(ep.frames is None for ep in episodes):
            _log.warning(
                "%s has no images (spr collect --image-size 0): the records will have none and "
                "spr train cannot use them; record with --image-size 128 (the default)",
                args.demos,
            )
        pipeline = build_pipeline(args, episodes)
        if args.overwrite:
            clear_records_folder(args.out, keep=[args.demos, args.annotations])
        summary = write_records(
            episodes,
            args.out,
            pipeline,
            settings=settings_of(args, episodes),
            demos_per_shard=args.demos_per_shard,
            progress=not args.quiet,
            skip_bad_demos=args.skip_bad_demos,
            wrist=not args.no_wrist,
        )
        _log.info(
            "%s: %d shards written, %d resumed, %d records; %d demos left out",
            args.out,
            summary.written,
            summary.skipped,
            summary.records,
            len(summary.skipped_demos),
        )
        if args.preview:
            paths = write_previews(RecordDataset(args.out), args.out / "preview", args.preview)
            _log.info("wrote %d previews to %s", len(paths), args.out / "preview")
    except CurationError as err:
        hint = "" if args.skip_bad_demos or err.demo is None else " (--skip-bad-demos leaves such demos out)"
        _log.error("curate failed: %s%s", err, hint)
        return 1
    except (DemoFileError, ValueError, OSError) as err:
        _log.error("curate failed: %s", err)
        return 1
    return 0
