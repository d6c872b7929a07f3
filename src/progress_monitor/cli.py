"""The ``progress-monitor`` command: ``replay`` and ``calibrate`` over recorded rollouts.

Exit codes: 0 done; 1 bad or empty input (a bad record with ``--strict``, no episode found, a plot
that cannot be drawn); 2 usage errors (bad arguments, a bad config or labels file, a log path that
names nothing); 3 calibration found no configuration within the false-alarm budget.

Over 400 lines: two subcommands that share their input handling (log discovery, ``--strict``,
labels) and exit codes; each half alone would import the other's helpers.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, Final, TextIO

from progress_monitor._config import MonitorConfig
from progress_monitor._errors import ConfigError
from progress_monitor.atomic import atomic_write
from progress_monitor.detectors._registry import DETECTORS, detector_type
from progress_monitor.detectors._spec import DetectorConfig
from progress_monitor.offline._calibrate import CalibrationGrid, CalibrationResult, calibrate
from progress_monitor.offline._logs import (
    Episode,
    LogFormatError,
    PartialRecordError,
    iter_episodes,
    recorded_rewinds,
)
from progress_monitor.offline._metrics import markdown_table
from progress_monitor.offline._progress import Progress
from progress_monitor.offline._replay import replay
from progress_monitor.offline._report import ReplayReport, firing_lines

__all__ = ["config_argument", "main"]

EXIT_OK: Final = 0
EXIT_BAD_INPUT: Final = 1
EXIT_USAGE: Final = 2
EXIT_INFEASIBLE: Final = 3
_MAX_WARNINGS: Final = 20


class _UsageError(Exception):
    pass


class _InputError(Exception):
    pass


def _ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, actual value: {text!r}"
        ) from None


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, actual value: {text!r}"
        ) from None


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="progress-monitor", description="Offline tools for the progress monitor."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("logs", nargs="+", help="log files, directories or glob patterns (either format)")
    common.add_argument("--labels", type=Path, help="JSON object: episode id -> success (true/false)")
    common.add_argument(
        "--query-every",
        type=int,
        default=None,
        metavar="K",
        help="spr logs: frames logged per model query (default: inferred from the repeated frames)",
    )
    common.add_argument("--strict", action="store_true", help="stop at the first bad record (exit 1)")
    common.add_argument("--quiet", action="store_true", help="no progress or warnings on stderr")

    rp = sub.add_parser("replay", parents=[common], help="run detector configurations over recorded rollouts")
    rp.add_argument(
        "-c",
        "--config",
        action="append",
        default=None,
        metavar="CFG",
        help="a MonitorConfig JSON file or preset:NAME (repeatable; default preset:paper)",
    )
    rp.add_argument("--firings", choices=("none", "first", "all"), default="first", help="firings to print")
    rp.add_argument(
        "--per-detector", action="store_true", help="also replay each detector of every config on its own"
    )
    rp.add_argument("--json", type=Path, metavar="OUT", help="also write the metrics as JSON")
    rp.add_argument("--plot", type=Path, metavar="OUT.png", help="draw a timeline (needs matplotlib)")
    rp.add_argument("--plot-episodes", type=int, default=6, metavar="N", help="episodes in the timeline")

    cp = sub.add_parser("calibrate", parents=[common], help="choose parameters with false alarms <= alpha")
    cp.add_argument("--alpha", type=float, required=True, help="false-alarm level on successes, in (0, 1)")
    cp.add_argument(
        "--base", default="preset:paper", metavar="CFG", help="config whose other settings are kept"
    )
    cp.add_argument(
        "--detectors",
        type=_names,
        default=None,
        metavar="TYPE,...",
        help="detectors to calibrate (the base's settings where it has them, else defaults); "
        f"default: the base's enabled ones. Types: {', '.join(DETECTORS)}",
    )
    cp.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="DETECTOR.PARAM=v1,v2",
        help="values searched for one parameter (repeatable), e.g. trajectory_stagnation.tolerance=0,2,4",
    )
    cp.add_argument("--count-windows", type=_ints, default=None, metavar="3,4,...")
    cp.add_argument("--count-confirms", type=_ints, default=None, metavar="2,...")
    cp.add_argument("--stagnation-windows", type=_ints, default=None, metavar="4,8,...")
    cp.add_argument("--tolerances", type=_floats, default=None, metavar="0,1,...")
    cp.add_argument(
        "--profile", type=float, default=0.5, help="fraction of calibration episodes fitted detectors fit on"
    )
    cp.add_argument("--holdout", type=float, default=0.3, help="fraction held out as the test split")
    cp.add_argument("--seed", type=int, default=0, help="seed of the calibration/test split")
    cp.add_argument("--out", type=Path, metavar="CFG.json", help="write the chosen MonitorConfig here")
    cp.add_argument("--json", type=Path, metavar="OUT", help="write the full calibration report as JSON")
    return parser


def _names(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip())


def config_argument(spec: str) -> MonitorConfig:
    """The config a command-line argument names: ``preset:NAME`` (:meth:`MonitorConfig.preset`) or a
    JSON file (:meth:`MonitorConfig.from_file`).

    Example:
        >>> config_argument("preset:sprvla") == MonitorConfig.preset("sprvla")
        True
    """
    if spec.startswith("preset:"):
        return MonitorConfig.preset(spec.removeprefix("preset:"))
    return MonitorConfig.from_file(spec)


def _config(spec: str) -> MonitorConfig:
    try:
        return config_argument(spec)
    except ConfigError as err:
        raise _UsageError(f"bad config {spec!r}: {err}") from None


def _config_name(spec: str, taken: set[str]) -> str:
    name = spec.removeprefix("preset:") if spec.startswith("preset:") else Path(spec).stem
    base, i = name, 2
    while name in taken:
        name, i = f"{base}-{i}", i + 1
    taken.add(name)
    return name


def _labels(path: Path | None) -> dict[str, bool] | None:
    if path is None:
        return None
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except OSError as err:
        raise _UsageError(f"cannot read labels file {str(path)!r}: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise _UsageError(f"{path}: labels file is not valid UTF-8 (byte {err.start})") from None
    except json.JSONDecodeError as err:
        raise _UsageError(f"{path}:{err.lineno}: labels file is not valid JSON: {err.msg}") from None
    except (ValueError, RecursionError) as err:  # too many digits, too deeply nested
        raise _UsageError(f"{path}: labels file is not valid JSON: {err}") from None
    if not isinstance(data, dict) or not all(isinstance(v, bool) for v in data.values()):
        raise _UsageError(f"{path}: labels must be a JSON object of episode id -> true/false")
    return data


class _Reader:
    """Streams episodes, reporting (or, with --strict, raising on) bad records, with progress."""

    def __init__(self, args: argparse.Namespace, label: str, stderr: TextIO) -> None:
        self.args, self.stderr = args, stderr
        self.bad = self.partial = 0
        self.rewound = 0  # episodes with a recorded rewind
        self.chunking: Counter[tuple[int | None, str]] = Counter()  # spr: (frames per query, how)
        self.progress = Progress(label, stream=stderr, enabled=not args.quiet)
        self.labels = _labels(args.labels)
        if args.query_every is not None and args.query_every < 1:
            raise _UsageError(f"--query-every must be >= 1, actual value: {args.query_every}")

    def warn(self, err: LogFormatError) -> None:
        if self.args.strict:
            raise _InputError(str(err))
        partial = isinstance(err, PartialRecordError)
        self.partial += partial
        self.bad += not partial
        if not self.args.quiet and self.bad + self.partial <= _MAX_WARNINGS:
            self.stderr.write(f"warning: {err}{'' if partial else ' (skipped)'}\n")

    def episodes(self) -> Iterator[Episode]:
        try:
            for episode in iter_episodes(
                self.args.logs, on_error=self.warn, labels=self.labels, query_every=self.args.query_every
            ):
                if episode.format == "spr":
                    how = str(episode.extra.get("frames_per_query_source"))
                    self.chunking[(episode.extra.get("frames_per_query"), how)] += 1
                    for note in episode.extra.get("notes", ()):
                        self.warn(PartialRecordError(episode.source, 0, str(note)))
                self.rewound += bool(recorded_rewinds(episode))
                yield episode
        except FileNotFoundError as err:
            raise _UsageError(str(err)) from None
        except OSError as err:  # a folder that cannot be searched ('replay /')
            raise _UsageError(f"cannot search the logs: {err.strerror or err}: {err.filename!r}") from None

    def close(self) -> None:
        self.progress.close()
        if self.args.quiet:
            return
        for (k, how), n in sorted(self.chunking.items(), key=lambda item: -item[1]):
            what = "one query per run of identical frames" if k is None else f"{k} frame(s) per query"
            self.stderr.write(f"spr logs: {what} ({how}) in {n} log(s)\n")
        if self.bad:
            self.stderr.write(f"warning: {self.bad} bad record(s) skipped\n")
        if self.partial:
            self.stderr.write(f"warning: {self.partial} record(s) read in part\n")


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before any work, an output path that cannot be written (exit 2, not a traceback)."""
    for option in ("json", "out", "plot"):
        path: Path | None = getattr(args, option, None)
        if path is None:
            continue
        flag = f"--{option}"
        if path.is_dir():
            raise _UsageError(f"{flag} must name a file, actual value: {str(path)!r} is a directory")
        if not path.parent.is_dir():
            raise _UsageError(f"{flag}: the folder {str(path.parent)!r} does not exist")
        if option == "plot" and path.suffix.lower() != ".png":
            raise _UsageError(f"--plot must name a .png file, actual value: {str(path)!r}")


def _per_detector(configs: dict[str, MonitorConfig]) -> dict[str, MonitorConfig]:
    """Each config's detectors alone (``NAME:count``, ``NAME:stagnation``...), when it has several."""
    out = {}
    for name, config in configs.items():
        enabled = [d for d in config.detectors if d.enabled]
        if len(enabled) > 1:
            for entry in enabled:
                out[f"{name}:{entry.short_label}"] = config.with_detectors([entry])
    return out


def _replay(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    _check_outputs(args)
    specs = args.config or ["preset:paper"]
    taken: set[str] = set()
    configs = {_config_name(spec, taken): _config(spec) for spec in specs}
    if args.per_detector:
        configs = {**configs, **_per_detector(configs)}
    reader = _Reader(args, "replay", err)
    report = ReplayReport(configs, plot_episodes=args.plot_episodes if args.plot is not None else 0)
    for result in replay(reader.episodes(), configs):
        reader.progress.update()
        report.add(result)
        if args.firings != "none":
            out.writelines(line + "\n" for line in firing_lines(result, args.firings))
    reader.close()
    if not report.episodes:
        raise _InputError(f"no episode found in {' '.join(args.logs)}")
    out.writelines(line + "\n" for line in report.missed_lines())
    out.write("\n" + report.table() + "\n")
    results = report.results()
    if args.json is not None:
        data = {
            "configs": {n: c.model_dump(mode="json") for n, c in configs.items()},
            "metrics": [m.to_dict() for m in results],
            "missed_failures": report.missed,
            "bad_records": reader.bad,
            "partial_records": reader.partial,
        }
        atomic_write(args.json, json.dumps(data, indent=2) + "\n")
    if args.plot is not None:
        from progress_monitor.offline._plots import plot_timeline

        try:
            plot_timeline(report.shown(), args.plot)
        except ImportError as error:
            raise _InputError(str(error)) from None
        out.write(f"timeline written to {args.plot}\n")
    return EXIT_OK


def _describe_entry(entry: DetectorConfig) -> str:
    keys = ("thresholds", "default") if entry.fitted else tuple(entry.calibration)
    shown = " ".join(f"{k}={getattr(entry, k)}" for k in keys)
    return f"{entry.detector_name} {shown}".strip()


def _describe(config: MonitorConfig) -> str:
    parts = [_describe_entry(d) for d in config.detectors if d.enabled]
    return "; ".join(parts) or "(no detector enabled)"


def _cell(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _calibration_report(result: CalibrationResult, out: TextIO) -> None:
    out.write(
        f"calibration: alpha={result.alpha:g}, {result.calibration_successes} calibration successes, "
        f"holdout={result.holdout:g}, seed={result.seed}, {len(result.detectors)} detector(s), "
        f"alpha/{len(result.detectors)} each\n\n"
    )
    out.write(
        "| detector | chain | budget | successes | allowed false alarms | chosen | false alarms "
        "| recall | queries to detection |\n"
    )
    out.write("|---|---|---|---|---|---|---|---|---|\n")
    for d in result.detectors:
        for p in d.picks:
            m = p.calibration
            chosen = "none" if p.config is None else f"[{p.position}] {_describe_entry(p.config)}"
            mark = " (kept)" if d.chosen is p else ""
            out.write(
                f"| {d.name}{mark} | {p.chain} | {p.budget:.4g} | {p.successes} | {p.allowed} | {chosen} "
                f"| {p.calibration_false_alarms} | {_cell(None if m is None else m.recall, 3)} "
                f"| {_cell(None if m is None else m.mean_queries_to_detection, 1)} |\n"
            )
    for note in result.notes:
        out.write(f"\nnote: {note}\n")
    if result.notes:
        out.write("\n")
    if result.config is not None:
        out.write(f"\nchosen: {_describe(result.config)}\n")
        if result.calibration is not None:
            out.write("\ncalibration split:\n\n" + markdown_table([result.calibration]) + "\n")
        if result.test is not None and result.test.episodes:
            out.write("\nheld-out test split:\n\n" + markdown_table([result.test]) + "\n")


def _base(args: argparse.Namespace) -> MonitorConfig:
    base = _config(args.base)
    if args.detectors is None:
        return base
    entries = []
    for name in args.detectors:
        try:
            kind = detector_type(name)
        except KeyError as err:
            raise _UsageError(f"--detectors: {err}") from None
        own = next((d for d in base.detectors if d.type == name), None)
        entries.append(kind.model_validate({"type": name}) if own is None else own.with_params(enabled=True))
    try:
        return base.with_detectors(entries)
    except ConfigError as err:
        raise _UsageError(f"--detectors: {err}") from None


def _calibrate(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    _check_outputs(args)
    base = _base(args)
    try:
        parsed = CalibrationGrid.parse(args.grid)
        grid = CalibrationGrid(
            parsed.values, args.count_windows, args.count_confirms, args.stagnation_windows, args.tolerances
        )
    except ConfigError as error:
        raise _UsageError(str(error)) from None
    reader = _Reader(args, "calibrate", err)
    try:
        result = calibrate(
            reader.episodes(),
            args.alpha,
            base=base,
            grid=grid,
            holdout=args.holdout,
            seed=args.seed,
            profile=args.profile,
            on_episode=lambda _: reader.progress.update(),
        )
    except ConfigError as error:
        raise _UsageError(str(error)) from None
    reader.close()
    if reader.progress.count == 0:
        raise _InputError(f"no episode found in {' '.join(args.logs)}")
    if result.rewound and not args.quiet:
        err.write(
            f"warning: {result.rewound} episode(s) contain rewinds of a recording monitor; calibrate on "
            "rollouts without the monitor (a rewind that rescued an episode is not a false alarm)\n"
        )
    _calibration_report(result, out)
    if reader.rewound:
        out.write(
            f"\nnote: {reader.rewound} episode(s) have a rewind of the recorded run; a rescued success "
            "counts here as a success the detector must not fire on. Calibrate on rollouts recorded "
            "without the monitor acting (no monitor, or rewind.enabled=false).\n"
        )
    if args.json is not None:
        atomic_write(args.json, json.dumps(result.to_dict(), indent=2) + "\n")
    if result.config is None:
        err.write("error: no configuration keeps false alarms within alpha; nothing written\n")
        return EXIT_INFEASIBLE
    if args.out is not None:
        atomic_write(args.out, result.config.model_dump_json(indent=2) + "\n")
        out.write(f"config written to {args.out}\n")
    return EXIT_OK


def main(
    argv: Sequence[str] | None = None, *, stdout: TextIO | None = None, stderr: TextIO | None = None
) -> int:
    """Run the command line; returns the exit code (see the module docstring).

    Example:
        >>> main(["replay", "no/such/dir/*.jsonl", "--quiet"], stderr=sys.stdout)
        progress-monitor: error: no log file matches 'no/such/dir/*.jsonl'
        2
    """
    out = sys.stdout if stdout is None else stdout
    err = sys.stderr if stderr is None else stderr
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    command: Any = _replay if args.command == "replay" else _calibrate
    try:
        code: int = command(args, out, err)
    except _UsageError as error:
        err.write(f"progress-monitor: error: {error}\n")
        return EXIT_USAGE
    except _InputError as error:
        err.write(f"progress-monitor: error: {error}\n")
        return EXIT_BAD_INPUT
    return code


if __name__ == "__main__":
    sys.exit(main())
