"""``spr train``: train the reference model on curated records.

Example::

    spr train --data out/records --config cfg.json --out runs/lift
    spr train --data rec/task0 rec/task1 rec/task2 --out runs/multi   # one model, several folders
    spr train --data rec/new --init runs/multi/model.safetensors --steps 1000 --out runs/tuned  # fine-tune
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_train_parser", "run_train"]

_log = logging.getLogger("spr.train")


def add_train_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``train`` subcommand to an ``argparse`` subparsers object."""
    p = subparsers.add_parser("train", help="train the reference SPR model on curated records")
    p.add_argument("--data", type=Path, nargs="+", required=True,
                   help="records folder(s) written by `spr curate` (several: trained together)")  # fmt: skip
    p.add_argument("--config", type=Path, default=None, help="training config JSON (default: the defaults)")
    p.add_argument("--out", type=Path, default=Path("runs/spr"), help="output folder (default runs/spr)")
    variants = ("full", "no_rewind", "no_semantics", "baseline", "no-rewind", "no-semantics")
    p.add_argument("--variant", choices=variants, default=None,
                   help="override the config's variant")  # fmt: skip
    p.add_argument("--steps", type=int, default=None, help="override the config's number of steps")
    p.add_argument("--init", type=Path, default=None, metavar="CHECKPOINT",
                   help="fine-tune: start from this checkpoint (weights, tokenizer, action statistics; "
                        "its model config must match the training config's)")  # fmt: skip
    p.add_argument(
        "--no-resume", action="store_true", help="start afresh (refused when --out already holds a run)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=run_train)
    return p


def run_train(args: argparse.Namespace) -> int:
    """Run ``spr train``; returns the exit status (errors are logged, naming the file)."""
    # OpenMP threads that wait passively instead of spinning: on a shared machine spinning threads
    # starve each other (measured: 2 threads at load 6.7 trained at 3.8 samples/s spinning, 11.8
    # passive). Read when torch loads its OpenMP runtime, so set before the first torch import.
    if "torch" not in sys.modules:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    try:
        from spr_reference.model.config import load_train_config
        from spr_reference.model.errors import ModelError
        from spr_reference.model.records import load_samples
        from spr_reference.model.train import train
    except ImportError as err:
        _log.error("spr train needs torch and safetensors (%s): pip install torch==2.13.0 safetensors", err)
        return 2
    try:
        config = load_train_config(args.config)
        update: dict[str, Any] = {"progress": not args.quiet}
        if args.variant is not None:
            update["variant"] = args.variant
        if args.steps is not None:
            update["steps"] = args.steps
        config = config.model_validate({**config.model_dump(), **update})
        samples = []
        for folder in args.data:
            part = load_samples(folder)
            _log.info("%d samples from %s", len(part), folder)
            samples.extend(part)
        result = train(samples, config, args.out, resume=not args.no_resume, init=args.init, log=_log.info)
    except (ModelError, ValueError, OSError) as err:
        _log.error("train failed: %s", err)
        return 1
    _log.info("wrote %s after %d steps (%.1f samples/s): %s", result.model_path, result.steps,
              result.samples_per_second, json.dumps(result.metrics))  # fmt: skip
    return 0
