"""How well checkpoints fit groups of curated records: teacher-forced metrics per group.

Which part of a training mix a model does not fit (docs/model.md, section 8.9, uses it on the
perturbed fine-tune's four demo sets). Each ``--group NAME=GLOB`` names records folders
(``spr curate`` output); from every folder it takes ``--per-folder`` records drawn with
``--seed``, and every ``--checkpoint NAME=PATH`` is scored on the same records with the training
run's own validation metrics (``spr_reference.model.train.evaluate``: loss, token, count, point and
action accuracy), forward and rewind records apart with ``--split-rewind``::

    python benchmarks/record_fit.py \\
        --checkpoint shipped=src/spr_reference/model/checkpoints/libero_object.safetensors \\
        --checkpoint tuned=benchmarks/checkpoints/libero_object-perturbed/libero_object.safetensors \\
        --group plain='runs/perturbed/records/*_replay' \\
        --group robot-init='runs/perturbed/records/*_robotinit'

The records a run trained on score as training frames, not held-out ones: a group that stays far
above the others after training is one the model did not fit.
"""

from __future__ import annotations

import argparse
import glob
import random
import sys
from pathlib import Path
from typing import Any


def _pairs(values: list[str], flag: str) -> list[tuple[str, str]]:
    out = []
    for value in values:
        name, sep, rest = value.partition("=")
        if not sep or not name or not rest:
            raise SystemExit(f"record_fit: {flag} must be NAME=VALUE, actual value: {value!r}")
        out.append((name, rest))
    return out


def _records(pattern: str, per_folder: int, seed: int) -> list[Any]:
    from spr_reference.model.records import load_samples

    folders = sorted(p for p in glob.glob(pattern) if Path(p).is_dir())
    if not folders:
        raise SystemExit(f"record_fit: no records folder matches {pattern!r}")
    samples: list[Any] = []
    for folder in folders:
        found = load_samples(folder)
        random.Random(seed).shuffle(found)
        samples += found[:per_folder]
    return samples


def _score(checkpoint: Any, samples: list[Any]) -> dict[str, float]:
    from spr_reference.model.grammar import Grammar
    from spr_reference.model.train import encode_samples, evaluate

    config = checkpoint.config
    data = encode_samples(
        samples,
        checkpoint.tokenizer,
        Grammar(checkpoint.tokenizer, config.answer),
        checkpoint.stats,
        "full",
        wrist=config.wrist,
        image_size=config.image_size,
        render_samples=config.render_samples,
    )
    index = list(range(len(data)))
    batches = [index[i : i + 32] for i in range(0, len(index), 32)]
    return evaluate(checkpoint.net, data, batches, config.max_instruction_tokens)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", action="append", required=True, metavar="NAME=PATH")
    parser.add_argument("--group", action="append", required=True, metavar="NAME=GLOB")
    parser.add_argument("--per-folder", type=int, default=40, help="records drawn per folder (default 40)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the draw (default 0)")
    parser.add_argument("--split-rewind", action="store_true", help="forward and rewind records apart")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    import torch

    from spr_reference.model.checkpoint import load_checkpoint

    torch.set_num_threads(args.threads)
    checkpoints = [(name, load_checkpoint(path)) for name, path in _pairs(args.checkpoint, "--checkpoint")]
    print("| group | records | checkpoint | loss | token acc | count acc | point err (px) | action err |")
    print("|---|---:|---|---:|---:|---:|---:|---:|")
    for group, pattern in _pairs(args.group, "--group"):
        samples = _records(pattern, args.per_folder, args.seed)
        parts = [(group, samples)]
        if args.split_rewind:
            parts = [(f"{group} (forward)", [s for s in samples if not s.rewind]),
                     (f"{group} (rewind)", [s for s in samples if s.rewind])]  # fmt: skip
        for label, part in parts:
            for name, checkpoint in checkpoints:
                m = _score(checkpoint, part)
                print(
                    f"| {label} | {len(part)} | {name} | {m['val_loss']:.3f} | {m['token_accuracy']:.3f} | "
                    f"{m['count_accuracy']:.3f} | {m['point_error_px']:.2f} | {m['action_error']:.4f} |",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
