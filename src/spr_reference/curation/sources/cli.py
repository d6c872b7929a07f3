"""``spr curate`` for the datasets people already have, and for SPRVLA's training layout.

Example::

    spr curate libero_spatial/ out/ --source libero
    spr curate libero_spatial_no_noops/ sprvla/ --format sprvla --action-vocab qwen2_vocab.json
    spr curate physical-intelligence-libero/ out/            # --source auto detects LeRobot

:func:`add_source_arguments` adds the options to the ``curate`` parser; ``run_curate`` hands a run
to :func:`run_sources` when :func:`wants_sources` says the input is not a harness file or the
output is SPRVLA's.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

__all__ = ["add_source_arguments", "run_sources", "wants_sources"]

_log = logging.getLogger("spr.curate")


def add_source_arguments(p: argparse.ArgumentParser) -> None:
    """The input-kind and output-format options of ``spr curate``."""
    from spr_reference.curation.sources import ORIENTATIONS, SOURCE_KINDS
    from spr_reference.curation.sprvla import STATS_SUFFIX

    p.add_argument(
        "--source",
        choices=("auto", *SOURCE_KINDS),
        default="auto",
        help="input kind: the harness's HDF5, LIBERO's released HDF5, the no-noops regeneration or a "
        "LeRobot v2.x/v3.0 folder (default auto: detected)",
    )
    p.add_argument(
        "--format",
        choices=("records", "sprvla"),
        default="records",
        help="output: our training records, or SPRVLA's <suite>/train/*.parquet (default records)",
    )
    p.add_argument(
        "--action-vocab",
        type=Path,
        default=None,
        metavar="JSON",
        help="sprvla: a tokenizer's token -> id map; actions are written as its tokens (default: bins)",
    )
    p.add_argument(
        "--vocab-size", type=int, default=151643, help="sprvla: base vocabulary size (Qwen2: 151643)"
    )
    p.add_argument(
        "--stats-suffix",
        default=STATS_SUFFIX,
        help=f"sprvla: dataset_statistics.json key is <suite><suffix> (default {STATS_SUFFIX!r})",
    )
    p.add_argument(
        "--orientation",
        choices=ORIENTATIONS,
        default="rot180",
        help="lerobot: how the dataset stores its images (default rot180, as LeRobot's LIBERO sets)",
    )
    p.add_argument(
        "--libero-suite",
        action="append",
        default=None,
        metavar="SUITE",
        help="look tasks up only in this LIBERO suite (repeatable; default: all)",
    )


def wants_sources(args: argparse.Namespace) -> bool:
    """Whether the run reads a non-harness dataset or writes SPRVLA's layout (resolves ``auto``)."""
    if args.source == "auto":
        from spr_reference.curation.sources import detect_source

        try:
            args.source = detect_source(args.demos)
        except (ValueError, OSError):
            args.source = "harness"  # the harness reader reports what is wrong with the file
    return bool(args.source != "harness" or args.format == "sprvla")


def _open(args: argparse.Namespace) -> Any:
    from spr_reference.curation.sources import open_source

    options: dict[str, Any] = {"wrist": not args.no_wrist}
    if args.libero_suite:
        options["suites"] = tuple(args.libero_suite)
    if args.source == "lerobot":
        options["orientation"] = args.orientation
    return open_source(args.demos, args.source, **options)


def run_sources(args: argparse.Namespace) -> int:
    """Curate a dataset into records or SPRVLA examples; raises what ``run_curate`` reports."""
    from spr_reference.curation.curate_steps import build_pipeline, clear_records_folder, settings_of
    from spr_reference.curation.preview import write_previews
    from spr_reference.curation.records import RecordDataset, write_records
    from spr_reference.curation.sources import LazyEpisodes

    if args.track != "exact":
        raise ValueError(f"--track {args.track} is only for harness demo files; datasets use the exact track")
    if args.source == "harness":
        from spr_reference.curation.hdf5 import read_hdf5_episodes

        episodes: Any = read_hdf5_episodes(args.demos, include_failed=args.include_failed)
        settings = settings_of(args, episodes)
    else:
        source = _open(args)
        episodes = LazyEpisodes(source)
        settings = {**settings_of(args, []), "source": source.settings(), "wrist": not args.no_wrist}
    pipeline = build_pipeline(args, [])
    if args.overwrite:  # only now that the input has been opened
        clear_records_folder(args.out, keep=[args.demos, args.annotations])
    common = {
        "settings": settings,
        "demos_per_shard": args.demos_per_shard,
        "progress": not args.quiet,
        "skip_bad_demos": args.skip_bad_demos,
    }
    if args.format == "records":
        summary = write_records(episodes, args.out, pipeline, wrist=not args.no_wrist, **common)
    else:
        summary = _write_sprvla(args, episodes, pipeline, common)
    _log.info(
        "%s: %d shards written, %d resumed, %d %s; %d demos left out",
        args.out,
        summary.written,
        summary.skipped,
        summary.records,
        "records" if args.format == "records" else "examples",
        len(summary.skipped_demos),
    )
    if args.preview and args.format == "records":
        paths = write_previews(RecordDataset(args.out), args.out / "preview", args.preview)
        _log.info("wrote %d previews to %s", len(paths), args.out / "preview")
    return 0


def _write_sprvla(args: argparse.Namespace, episodes: Any, pipeline: Any, common: dict[str, Any]) -> Any:
    from tqdm import tqdm

    from spr_reference.curation.sprvla import statistics_by_suite, suite_of, write_sprvla

    vocab = None
    if args.action_vocab is not None:
        try:
            vocab = {
                str(k): int(v) for k, v in json.loads(args.action_vocab.read_text(encoding="utf-8")).items()
            }
        except (json.JSONDecodeError, AttributeError, TypeError, ValueError) as err:
            raise ValueError(f"{args.action_vocab}: must be a JSON object of token -> id ({err})") from None
    if isinstance(episodes, list):
        pairs: Any = ((suite_of(ep), ep.actions) for ep in episodes)
    else:
        refs = tqdm(episodes.refs, desc="statistics", unit="demo", disable=not common["progress"])
        pairs = ((suite_of_ref(ref), episodes.source.actions(ref)) for ref in refs)
    stats = statistics_by_suite(pairs)
    wrist = not args.no_wrist and _has_wrist(episodes)
    return write_sprvla(
        episodes,
        args.out,
        pipeline,
        stats=stats,
        vocab=vocab,
        vocab_size=args.vocab_size,
        text_actions=not args.no_text_actions,
        wrist=wrist,
        stats_suffix=args.stats_suffix,
        **common,
    )


def suite_of_ref(ref: Any) -> str:
    """The output suite of a listed demo whose task is unknown."""
    from spr_reference.curation.sprvla import DEFAULT_SUITE

    return str(ref.suite) if ref.suite else DEFAULT_SUITE


def _has_wrist(episodes: Any) -> bool:
    if isinstance(episodes, list):
        return bool(episodes) and all(ep.wrist_frames is not None for ep in episodes)
    return bool(getattr(episodes.source, "wrist", False) or getattr(episodes.source, "wrist_key", None))
