"""A detection benchmark: detectors calibrated on one set of rollouts, measured on another.

For rollouts recorded **without** the monitor (or whose monitor never rewound), it reports per
configuration the true-positive rate on failures, the false-alarm rate on successes and the
detection time (the query of the first firing, and that query as a fraction of the episode), and
per detector the ROC over its parameter (the calibration chain, most conservative first). The
configurations: the presets; each detector calibrated alone at ``alpha``; the detectors calibrated
together (``alpha`` split across them); and the baselines, a fixed time budget ("fire at query
T") and the count confidence, in the same table. ``benchmarks/detection.py`` is its command line;
``docs/detection.md`` states the method.
"""

from __future__ import annotations

import itertools
import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from progress_monitor._config import MonitorConfig
from progress_monitor.detectors._registry import detector_type
from progress_monitor.detectors._spec import DetectorConfig
from progress_monitor.offline._calibrate import CalibrationGrid, calibrate, has_rewinds
from progress_monitor.offline._replay import replay_episode
from progress_monitor.offline._schema import Episode

__all__ = [
    "BASELINES",
    "DETECTORS",
    "TOGETHER",
    "DetectionBenchmark",
    "DetectionRow",
    "RocCurve",
    "parse_states",
    "plot_roc",
    "run_benchmark",
    "select_episodes",
]

BASELINES = ("time_budget", "count_confidence")
"""Detector types reported as baselines."""
DETECTORS = (
    "count_regression",
    "debounced_count_regression",
    "trajectory_stagnation",
    "progress_stall",
    "count_confidence",
    "time_budget",
)
"""The detector types the benchmark calibrates alone and sweeps by default."""
TOGETHER = ("debounced_count_regression", "trajectory_stagnation", "progress_stall")
"""The detector types it calibrates together by default."""


def parse_states(text: str) -> frozenset[int]:
    """``"0-39,45"`` -> the initial-state indices it names.

    Raises:
        ValueError: the text is not comma-separated integers or ranges.

    Example:
        >>> sorted(parse_states("0-2,7"))
        [0, 1, 2, 7]
    """
    out: set[int] = set()
    for part in text.split(","):
        low, dash, high = part.strip().partition("-")
        try:
            out.update(range(int(low), int(high) + 1) if dash else (int(low),))
        except ValueError:
            raise ValueError(f"expected states like 0-39,45, actual value: {text!r}") from None
    return frozenset(out)


def select_episodes(
    episodes: Iterable[Episode], *, states: frozenset[int] | None = None, policy: str | None = None
) -> tuple[list[Episode], Counter[str]]:
    """The labelled episodes without a recorded rewind, optionally of some initial states and one
    policy (``extra["init_state"]``, ``extra["policy"]``, as ``spr eval`` logs them), and why the
    others were left out."""
    kept: list[Episode] = []
    skipped: Counter[str] = Counter()
    for episode in episodes:
        extra = episode.extra or {}
        if episode.success is None:
            skipped["unlabelled"] += 1
        elif has_rewinds(episode):
            skipped["rewound by the recording monitor"] += 1
        elif policy is not None and extra.get("policy") != policy:
            skipped[f"policy is not {policy}"] += 1
        elif states is not None and extra.get("init_state") not in states:
            skipped["initial state not selected"] += 1
        else:
            kept.append(episode)
    return kept, skipped


@dataclass(frozen=True, slots=True)
class DetectionRow:
    """How one configuration did on the test episodes.

    Attributes:
        name: the configuration's name.
        kind: ``"preset"``, ``"calibrated"`` (one detector alone), ``"calibrated together"`` or
            ``"baseline"``.
        failures: test failures; ``successes``: test successes.
        detected: failures it fired on; ``false_alarms``: successes it fired on.
        tpr: ``detected / failures``; ``fpr``: ``false_alarms / successes`` (``None`` without any).
        first_query: mean 1-based query of the first firing on detected failures.
        fraction: mean of that query divided by the episode's queries.
        config: the configuration (``None`` when calibration chose nothing).
        note: why there is no configuration, or what to know about it.
    """

    name: str
    kind: str
    failures: int
    successes: int
    detected: int
    false_alarms: int
    tpr: float | None
    fpr: float | None
    first_query: float | None
    fraction: float | None
    config: MonitorConfig | None = None
    note: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        out = {name: getattr(self, name) for name in self.__slots__ if name != "config"}
        out["config"] = None if self.config is None else self.config.model_dump(mode="json")
        return out


@dataclass(frozen=True, slots=True)
class RocCurve:
    """One detector's chain on the test episodes: ``(parameters, fpr, tpr)`` per position.

    ``auc`` is the area under the curve closed by ``(0, 0)`` and ``(1, 1)`` (trapezoids).
    """

    name: str
    points: tuple[tuple[str, float, float], ...]
    auc: float


@dataclass(frozen=True, slots=True)
class DetectionBenchmark:
    """What :func:`run_benchmark` measured."""

    alpha: float
    calibration_episodes: int
    calibration_failures: int
    test_episodes: int
    test_failures: int
    rows: tuple[DetectionRow, ...]
    curves: tuple[RocCurve, ...]
    notes: tuple[str, ...] = field(default=())

    def markdown(self) -> str:
        """The docs-ready tables: configurations, then the area under each ROC curve."""

        def cell(value: float | None, digits: int = 3) -> str:
            return "-" if value is None else f"{value:.{digits}f}"

        lines = [
            f"Calibration: {self.calibration_episodes} episodes ({self.calibration_failures} failures); "
            f"test: {self.test_episodes} episodes ({self.test_failures} failures); alpha = {self.alpha:g}.",
            "",
            "| configuration | kind | TPR (failures detected) | FPR (false alarms) | first firing (query) "
            "| first firing (fraction of episode) |",
            "|---|---|---|---|---|---|",
        ]
        for r in self.rows:
            tpr = "-" if r.tpr is None else f"{cell(r.tpr)} ({r.detected}/{r.failures})"
            fpr = "-" if r.fpr is None else f"{cell(r.fpr)} ({r.false_alarms}/{r.successes})"
            name = r.name if r.note is None else f"{r.name} ({r.note})"
            lines.append(
                f"| {name} | {r.kind} | {tpr} | {fpr} | {cell(r.first_query, 1)} | {cell(r.fraction, 2)} |"
            )
        lines += ["", "| detector (ROC over its parameter) | points | AUC |", "|---|---|---|"]
        lines += [f"| {c.name} | {len(c.points)} | {c.auc:.3f} |" for c in self.curves]
        lines += [f"\nnote: {n}" for n in self.notes]
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {
            "alpha": self.alpha,
            "calibration_episodes": self.calibration_episodes,
            "calibration_failures": self.calibration_failures,
            "test_episodes": self.test_episodes,
            "test_failures": self.test_failures,
            "rows": [r.to_dict() for r in self.rows],
            "curves": [
                {"name": c.name, "auc": c.auc, "points": [list(p) for p in c.points]} for c in self.curves
            ],
            "notes": list(self.notes),
        }


class _Tally:
    def __init__(self) -> None:
        self.failures = self.successes = self.detected = self.false_alarms = 0
        self.query_sum = self.fraction_sum = 0.0

    def add(self, success: bool, first: int | None, queries: int) -> None:
        if success:
            self.successes += 1
            self.false_alarms += first is not None
        else:
            self.failures += 1
            if first is not None:
                self.detected += 1
                self.query_sum += first + 1
                self.fraction_sum += (first + 1) / max(queries, 1)

    def row(
        self, name: str, kind: str, config: MonitorConfig | None, note: str | None = None
    ) -> DetectionRow:
        def ratio(a: float, b: int) -> float | None:
            return a / b if b else None

        return DetectionRow(
            name,
            kind,
            self.failures,
            self.successes,
            self.detected,
            self.false_alarms,
            ratio(self.detected, self.failures),
            ratio(self.false_alarms, self.successes),
            ratio(self.query_sum, self.detected),
            ratio(self.fraction_sum, self.detected),
            config,
            note,
        )


def _describe(entry: DetectorConfig) -> str:
    keys = ("thresholds", "default") if entry.fitted else tuple(entry.calibration)
    return " ".join(f"{k}={getattr(entry, k)}" for k in keys)


def _fitted_chain(
    entry: DetectorConfig, episodes: Sequence[Episode], grid: CalibrationGrid, strict: bool
) -> tuple[DetectorConfig, ...]:
    recorder = entry.recorder()  # type: ignore[attr-defined]
    profile = []
    for episode in episodes:
        if episode.success:
            recorder.clear()
            replay_episode(episode, {"r": recorder}, first_only=True, strict=strict)
            profile.append(recorder.segments)
    return tuple(entry.fit_chain(profile, grid.for_detector(entry)))  # type: ignore[attr-defined]


def _auc(points: list[tuple[float, float]]) -> float:
    """Trapezoids under ``(0, 0)``, the points (monotone along a chain) and ``(1, 1)``."""
    ordered = [(0.0, 0.0), *sorted(points), (1.0, 1.0)]
    return sum((b[0] - a[0]) * (a[1] + b[1]) / 2 for a, b in itertools.pairwise(ordered))


def run_benchmark(
    calibration: Sequence[Episode],
    test: Sequence[Episode],
    *,
    alpha: float = 0.1,
    detectors: Sequence[str] = DETECTORS,
    together: Sequence[str] = TOGETHER,
    presets: Mapping[str, MonitorConfig] | None = None,
    base: MonitorConfig | None = None,
    grid: CalibrationGrid | None = None,
    seed: int = 0,
) -> DetectionBenchmark:
    """Calibrate on ``calibration``, measure on ``test`` (both labelled, monitor-free episodes).

    Args:
        calibration: the rollouts calibration sees (e.g. from the training initial states).
        test: the held-out rollouts every number is measured on.
        alpha: the false-alarm level of every calibration.
        detectors: detector types, each calibrated alone and swept over its parameter (ROC).
        together: detector types calibrated together (``alpha`` split across them); empty: none.
        presets: named configurations measured as they are (default: ``paper`` and ``sprvla``).
        base: the rewind and parse settings of calibrated configurations (default: ``paper``).
        grid: the values searched (default: each detector's own).
        seed: the seed of the profile split of fitted detectors.

    Raises:
        KeyError: an unknown detector type (the message lists the valid ones).
    """
    base = MonitorConfig.preset("paper") if base is None else base
    grid = CalibrationGrid() if grid is None else grid
    presets = {p: MonitorConfig.preset(p) for p in ("paper", "sprvla")} if presets is None else presets
    strict = base.parse == "strict"
    entries = {name: detector_type(name).model_validate({"type": name}) for name in (*detectors, *together)}
    notes: list[str] = []
    configs: dict[str, MonitorConfig] = dict(presets)
    rows: list[tuple[str, str, str | None]] = [(n, "preset", None) for n in presets]
    calibrated: dict[str, MonitorConfig | None] = {}

    def calibrated_config(kinds: Sequence[str]) -> tuple[MonitorConfig | None, str | None]:
        result = calibrate(
            calibration, alpha, base=base.with_detectors([entries[k] for k in kinds]), grid=grid,
            holdout=0.0, seed=seed,
        )  # fmt: skip
        return result.config, "; ".join(result.notes) or None

    for kind in detectors:
        config, note = calibrated_config([kind])
        calibrated[kind] = config
        label = "baseline" if kind in BASELINES else "calibrated"
        rows.append((f"{kind} (calibrated)", label, note if config is None else None))
        if config is not None:
            configs[f"{kind} (calibrated)"] = config
    if together:
        config, note = calibrated_config(together)
        name = f"{' + '.join(entries[k].short_label for k in together)} (calibrated together)"
        rows.append((name, "calibrated together", note if config is None else None))
        if config is not None:
            configs[name] = config
    chains: dict[str, tuple[DetectorConfig, ...]] = {}
    for kind in detectors:
        entry = entries[kind]
        if entry.fitted:
            chains[kind] = _fitted_chain(entry, calibration, grid, strict)
        else:
            for j, chain in enumerate(entry.calibration_chains(grid.for_detector(entry))):
                chains[kind if j == 0 else f"{kind} [chain {j}]"] = chain
    sweep = {f"{c}#{k}": base.with_detectors([e]) for c, chain in chains.items() for k, e in enumerate(chain)}
    tallies = {name: _Tally() for name in [*configs, *sweep]}
    confidence_seen = False
    for episode in test:
        confidence_seen = confidence_seen or any(
            q.plan is not None and q.plan.count_confidence is not None for q in episode.queries
        )
        replayed = replay_episode(episode, {**configs, **sweep}, first_only=True, strict=strict)
        for name, tally in tallies.items():
            first = replayed.first(name)
            tally.add(bool(episode.success), None if first is None else first.index, len(episode.queries))
    if not confidence_seen and "count_confidence" in detectors:
        notes.append("the test logs hold no count confidence (Plan.count_confidence): its rows cannot fire")
    failures = sum(1 for e in test if not e.success)
    out_rows = [
        tallies[name].row(name, kind, configs[name])
        if name in configs
        else DetectionRow(
            name, kind, failures, len(test) - failures, 0, 0, None, None, None, None, None, note
        )
        for name, kind, note in rows
    ]
    curves = []
    for c, chain in chains.items():
        points = []
        for k, entry in enumerate(chain):
            t = tallies[f"{c}#{k}"]
            if t.successes and t.failures:
                points.append((_describe(entry), t.false_alarms / t.successes, t.detected / t.failures))
        curves.append(
            RocCurve(c, tuple(points), _auc([(f, t) for _, f, t in points]) if points else math.nan)
        )
    return DetectionBenchmark(
        alpha,
        len(calibration),
        sum(1 for e in calibration if not e.success),
        len(test),
        failures,
        tuple(out_rows),
        tuple(curves),
        tuple(notes),
    )


def plot_roc(bench: DetectionBenchmark, path: str | Path) -> Path:
    """Draw the ROC curves and detection times into a PNG (matplotlib; see ``benchmark_plot``).

    Raises:
        ImportError: matplotlib is missing (the message says what to install).
    """
    from progress_monitor.offline._benchmark_plot import plot_benchmark

    return plot_benchmark(bench, path)
