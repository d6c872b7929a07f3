"""Detection benchmark: calibrate detectors on one set of rollouts, measure them on held-out ones.

Input: per-query rollout logs, as ``spr eval`` writes them for every episode (``<out>/logs/*.jsonl``;
give the ``--out`` folder itself or the logs), or any ``progress-monitor`` rollout / SPR logs.
Use rollouts without the monitor (``--policies spr+no-monitor``): episodes a recording monitor
rewound are left out (their outcome is not the policy's), and so are unlabelled ones.

Output (``--out DIR``): ``detection.md`` (the docs-ready table: TPR on failures, false alarms on
successes, the query of the first firing and its fraction of the episode, per configuration; the
AUC of each detector's ROC over its parameter), ``detection.png`` (ROC curves and detection
times) and ``detection.json``; the table is printed too. The method is in ``docs/detection.md``.

Example (LIBERO-Object: the shipped model was trained on states 0-19 of each task)::

    spr eval --tasks libero_object --suite nominal,drop,faults --policies spr+no-monitor \\
        --episodes 20 --first-episode 0 --steps-factor 2 --out runs/detection/train
    spr eval --tasks libero_object --suite nominal,drop,faults --policies spr+no-monitor \\
        --episodes 10 --first-episode 40 --steps-factor 2 --out runs/detection/held
    python benchmarks/detection.py --calibration runs/detection/train --test runs/detection/held \\
        --alpha 0.05 --out docs/figures/detection/libero_object

One folder holding every state works too: ``--calibration runs/all --calibration-states 0-19
--test runs/all --test-states 40-49``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from progress_monitor import ConfigError, iter_episodes
from progress_monitor.cli import config_argument
from progress_monitor.offline import CalibrationGrid, LogFormatError
from progress_monitor.offline._benchmark import (
    DETECTORS,
    TOGETHER,
    parse_states,
    plot_roc,
    run_benchmark,
    select_episodes,
)


def _sources(items: Sequence[str]) -> list[str]:
    """An ``spr eval`` output folder means its ``logs/``; anything else is passed on as given."""
    return [str(Path(s) / "logs") if (Path(s) / "logs").is_dir() else s for s in items]


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _names(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip())


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="benchmarks/detection.py", description=__doc__.splitlines()[0])
    p.add_argument("--calibration", nargs="+", required=True, metavar="SRC", help="rollouts to calibrate on")
    p.add_argument("--test", nargs="+", required=True, metavar="SRC", help="held-out rollouts to measure on")
    p.add_argument("--calibration-states", type=parse_states, default=None, metavar="0-19", help="keep these")
    p.add_argument("--test-states", type=parse_states, default=None, metavar="40-49", help="keep these")
    p.add_argument(
        "--policy", default=None, help="keep the episodes of this policy only (e.g. spr+no-monitor)"
    )
    p.add_argument("--alpha", type=float, default=0.1, help="false-alarm level of every calibration")
    p.add_argument("--detectors", type=_names, default=DETECTORS, metavar="TYPE,...", help="calibrated alone")
    p.add_argument(
        "--together", type=_names, default=TOGETHER, metavar="TYPE,...", help="calibrated together"
    )
    p.add_argument("--base", default="preset:paper", metavar="CFG", help="rewind and parse settings kept")
    p.add_argument("--grid", action="append", default=[], metavar="DETECTOR.PARAM=v1,v2")
    p.add_argument("--seed", type=int, default=0, help="seed of the profile split of fitted detectors")
    p.add_argument("--out", type=Path, default=None, help="write detection.md, .png and .json here")
    p.add_argument("--force", action="store_true", help="replace the files of an earlier run in --out")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; 0 done, 1 no usable episode, 2 bad arguments."""
    args = _parser().parse_args(argv)
    try:
        base = config_argument(args.base)
        grid = CalibrationGrid.parse(args.grid)
    except ConfigError as err:
        print(f"detection: error: {err}", file=sys.stderr)
        return 2
    names = ("detection.md", "detection.json", "detection.png")
    if args.out is not None and not args.force and any((args.out / n).exists() for n in names):
        print(
            f"detection: error: {args.out} already holds a benchmark; pass --force to replace it",
            file=sys.stderr,
        )
        return 2
    bad = 0

    def warn(err: LogFormatError) -> None:
        nonlocal bad
        bad += 1
        if bad <= 10:
            print(f"warning: {err} (skipped)", file=sys.stderr)

    sets = {}
    for name, sources, states in (
        ("calibration", args.calibration, args.calibration_states),
        ("test", args.test, args.test_states),
    ):
        try:
            episodes = iter_episodes(_sources(sources), on_error=warn)
            kept, skipped = select_episodes(episodes, states=states, policy=args.policy)
        except FileNotFoundError as err:
            print(f"detection: error: {err}", file=sys.stderr)
            return 2
        if not kept or all(e.success for e in kept):
            print(
                f"detection: error: no usable {name} episode (with failures) in {' '.join(sources)}",
                file=sys.stderr,
            )
            return 1
        for reason, count in sorted(Counter(skipped).items()):
            print(f"{name}: {count} episode(s) left out: {reason}", file=sys.stderr)
        sets[name] = kept
    try:
        bench = run_benchmark(
            sets["calibration"],
            sets["test"],
            alpha=args.alpha,
            detectors=args.detectors,
            together=args.together,
            base=base,
            grid=grid,
            seed=args.seed,
        )
    except (KeyError, ConfigError) as err:
        print(f"detection: error: {err}", file=sys.stderr)
        return 2
    command = "python benchmarks/detection.py " + " ".join(sys.argv[1:] if argv is None else argv)
    text = bench.markdown() + f"\nRegenerate: `{command}`\n"
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        _write(args.out / "detection.md", text)
        _write(
            args.out / "detection.json", json.dumps({**bench.to_dict(), "command": command}, indent=2) + "\n"
        )
        plot_roc(bench, args.out / "detection.png")
        print(f"wrote {args.out}/detection.md, detection.json, detection.png", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
