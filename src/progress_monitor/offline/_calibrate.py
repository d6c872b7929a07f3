"""Calibration: pick detector parameters whose false-alarm rate on successes is at most ``alpha``.

The method (stated with its assumptions in ``docs/detectors.md``) is split-conformal, one
detector at a time, with the budget split across detectors (Bonferroni):

1. Every enabled detector ``d`` of the base configuration (``D`` of them) gets ``alpha / D``.
   Its family is fixed before any data is seen: chains of its own parameters
   (:meth:`~progress_monitor.detectors.DetectorConfig.calibration_chains`), most conservative
   first, along which firing is monotone; its budget is split again over its ``J_d`` chains. A
   *fitted* detector (:class:`~progress_monitor.ProgressStallConfig`) builds its one chain from a
   seeded *profile* part of the calibration successes, which its conformal step then leaves out.
2. Every labelled episode is assigned to the calibration or the test split by a seeded hash of its
   id (``holdout`` is the test fraction), independently of its content and of the log order.
3. For a calibration success ``i`` and chain ``j`` the *score* ``s_ij`` is the position of the
   first configuration of the chain that fires on it (``inf`` if none does). With ``n``
   calibration successes and budget ``b`` the chain keeps the least conservative position ``k``
   with ``#{i : s_ij <= k} <= floor(b * (n + 1)) - 1``.
4. Each detector keeps its chain pick with the highest detection rate on calibration failures;
   a detector whose pick detects no calibration failure is dropped (that only lowers false alarms).
   The result is the base configuration with the kept detectors, combined by ``any``.

Guarantee: for a new successful rollout exchangeable with the calibration successes,
``P(the chosen configuration fires on it) <= alpha`` (over the draw of both).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from progress_monitor._config import MonitorConfig
from progress_monitor._errors import ConfigError
from progress_monitor.detectors._spec import DetectorConfig
from progress_monitor.offline._calibration_grid import CalibrationGrid
from progress_monitor.offline._calibration_picks import (
    ChainPick,
    DetectorCalibration,
    allowed_false_alarms,
    first_of,
    pick_chain,
    power_key,
    rows_metrics,
    split_of,
)
from progress_monitor.offline._logs import Episode, recorded_rewinds
from progress_monitor.offline._metrics import DetectionMetrics
from progress_monitor.offline._replay import replay_episode

__all__ = [
    "CalibrationGrid",
    "CalibrationResult",
    "ChainPick",
    "DetectorCalibration",
    "allowed_false_alarms",
    "build_chains",
    "calibrate",
    "has_rewinds",
    "split_of",
]


def build_chains(grid: CalibrationGrid, base: MonitorConfig) -> dict[str, list[tuple[DetectorConfig, ...]]]:
    """Each enabled, not fitted detector of ``base`` -> its chains (see the module docs).

    Raises:
        ConfigError: a grid value leaves a parameter with no valid value.
    """
    return {
        d.detector_name: d.calibration_chains(grid.for_detector(d))
        for d in base.detectors
        if d.enabled and not d.fitted
    }


def has_rewinds(episode: Episode) -> bool:
    """Whether the recording monitor rewound in ``episode`` (a :func:`recorded_rewinds` start)."""
    return bool(recorded_rewinds(episode))


@dataclass(frozen=True, slots=True)
class CalibrationResult:
    """The outcome of :func:`calibrate`.

    Attributes:
        alpha: the false-alarm level asked for.
        seed: the split seed.
        holdout: the test fraction.
        detectors: what calibration did for each detector of the base.
        config: the chosen configuration (``None``: no detector fits its budget).
        calibration: metrics of ``config`` on the calibration split.
        test: metrics of ``config`` on the test split (``None`` without a choice).
        calibration_successes: ``n``.
        unlabelled: episodes skipped for want of a label.
        rewound: labelled episodes in which the recording monitor rewound (see the notes).
        notes: what the numbers cannot say by themselves.
    """

    alpha: float
    seed: int
    holdout: float
    detectors: tuple[DetectorCalibration, ...]
    config: MonitorConfig | None
    calibration: DetectionMetrics | None
    test: DetectionMetrics | None
    calibration_successes: int
    unlabelled: int
    rewound: int = 0
    notes: tuple[str, ...] = ()

    @property
    def chosen(self) -> tuple[DetectorCalibration, ...]:
        """The detectors kept in :attr:`config`."""
        return tuple(d for d in self.detectors if d.included)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary."""
        return {
            "alpha": self.alpha,
            "seed": self.seed,
            "holdout": self.holdout,
            "calibration_successes": self.calibration_successes,
            "unlabelled": self.unlabelled,
            "rewound": self.rewound,
            "detectors": [d.to_dict() for d in self.detectors],
            "chosen": None
            if self.config is None
            else {
                "config": self.config.model_dump(mode="json"),
                "detectors": [d.name for d in self.chosen],
                "calibration": None if self.calibration is None else self.calibration.to_dict(),
            },
            "test": None if self.test is None else self.test.to_dict(),
            "notes": list(self.notes),
        }


# Per labelled episode: label, query count, split, profile flag, per detector its firsts.
_Row = tuple[bool, int, str, bool, tuple[Any, ...]]


def calibrate(
    episodes: Iterable[Episode],
    alpha: float,
    *,
    base: MonitorConfig | None = None,
    grid: CalibrationGrid | None = None,
    holdout: float = 0.3,
    seed: int = 0,
    profile: float = 0.5,
    on_episode: Callable[[Episode], None] | None = None,
) -> CalibrationResult:
    """Choose a configuration whose false-alarm rate on successful rollouts is at most ``alpha``.

    Episodes stream: each is replayed once under every configuration of every chain, and only a
    few integers per episode are kept (its label, length and first firing per configuration; for
    a fitted detector, the steps of its count readings).

    Args:
        episodes: labelled episodes (unlabelled ones are counted and skipped). Calibrate on
            rollouts *without* the monitor: a rewind changes the outcome (``rewound`` counts them).
        alpha: the false-alarm level, in (0, 1).
        base: the detectors to calibrate (its enabled ones) and every other setting kept
            (default: ``MonitorConfig()``); ``combine`` must be ``"any"``.
        grid: the parameter values searched (default: each detector's own).
        holdout: the fraction of episodes held out as the test split, in [0, 1).
        seed: the split seed.
        profile: the fraction of calibration episodes a fitted detector is fitted on, in (0, 1).
        on_episode: called after each episode (progress display).

    Example:
        >>> from progress_monitor import Plan
        >>> from progress_monitor.offline import Episode, QueryRecord
        >>> def ep(i, counts, ok):
        ...     qs = tuple(QueryRecord(q, None, None, None, Plan(count=c), None, False)
        ...                for q, c in enumerate(counts))
        ...     return Episode(f"ep{i}", "-", "rollout", "t", ok, None, qs)
        >>> eps = [ep(i, [2, 2, 1, 1], True) for i in range(19)] + [ep(99, [1, 2, 2, 2], False)]
        >>> result = calibrate(eps, 0.1, base=MonitorConfig.preset("sprvla"), holdout=0.0)
        >>> result.calibration.recall, result.calibration.false_alarm_rate
        (1.0, 0.0)
    """
    if not 0 < alpha < 1:
        raise ConfigError("alpha", alpha, "must be in (0, 1)")
    if not 0 <= holdout < 1:
        raise ConfigError("holdout", holdout, "must be in [0, 1)")
    if not 0 < profile < 1:
        raise ConfigError("profile", profile, "must be in (0, 1)")
    base = MonitorConfig() if base is None else base
    grid = CalibrationGrid() if grid is None else grid
    if base.combine != "any":
        raise ConfigError("combine", base.combine, "calibration combines detectors with 'any' only")
    active = [d for d in base.detectors if d.enabled]
    if not active:
        raise ConfigError("detectors", [d.detector_name for d in base.detectors], "no enabled detector")
    chains = build_chains(grid, base)
    for d in active:  # a bad grid fails before any episode is read
        if d.fitted:
            d.calibration_axes(grid.for_detector(d))
    specs: dict[str, Any] = {}
    recorders: dict[str, Any] = {}
    for i, d in enumerate(active):
        if d.fitted:
            recorders[d.detector_name] = specs[f"{i}:rec"] = d.recorder()  # type: ignore[attr-defined]
            continue
        for j, chain in enumerate(chains[d.detector_name]):
            for k, c in enumerate(chain):
                specs[f"{i}:{j}:{k}"] = base.with_detectors([c])
    rows: list[_Row] = []
    unlabelled = rewound = 0
    strict = base.parse == "strict"
    for episode in episodes:
        if episode.success is None:
            unlabelled += 1
        else:
            rewound += has_rewinds(episode)
            for recorder in recorders.values():
                recorder.clear()
            replayed = replay_episode(episode, specs, first_only=True, strict=strict)
            index = {q.query: n for n, q in enumerate(episode.queries)}
            firsts: list[Any] = []
            for i, d in enumerate(active):
                if d.fitted:
                    segs = recorders[d.detector_name].segments
                    firsts.append(tuple((c, tuple(index[s] for s in steps)) for c, steps in segs))
                else:
                    firsts.append(
                        tuple(
                            tuple(first_of(replayed.first(f"{i}:{j}:{k}")) for k in range(len(chain)))
                            for j, chain in enumerate(chains[d.detector_name])
                        )
                    )
            split = split_of(episode.episode_id, seed, holdout)
            in_profile = (
                split == "calibration" and split_of(f"profile:{episode.episode_id}", seed, profile) == "test"
            )
            rows.append((episode.success, len(episode.queries), split, in_profile, tuple(firsts)))
        if on_episode is not None:
            on_episode(episode)
    return _choose(rows, active, chains, grid, base, alpha, seed, holdout, unlabelled, rewound)


Positions = Callable[[_Row], tuple[tuple[int | None, ...], ...]]


def _scored(
    i: int,
    d: DetectorConfig,
    calibration: list[_Row],
    chains: dict[str, list[tuple[DetectorConfig, ...]]],
    grid: CalibrationGrid,
) -> tuple[tuple[tuple[DetectorConfig, ...], ...], list[_Row], Positions]:
    """Detector ``i``'s chains, the calibration rows it is scored on, and its firsts per row."""
    if not d.fitted:

        def recorded(row: _Row) -> tuple[tuple[int | None, ...], ...]:
            return row[4][i]  # type: ignore[no-any-return]

        return tuple(chains[d.detector_name]), calibration, recorded
    profile = [r[4][i] for r in calibration if r[0] and r[3]]
    chain: tuple[DetectorConfig, ...] = d.fit_chain(profile, grid.for_detector(d))  # type: ignore[attr-defined]

    def fitted(row: _Row) -> tuple[tuple[int | None, ...], ...]:
        return (tuple(c.first_firing(row[4][i]) for c in chain),)  # type: ignore[attr-defined]

    return ((chain,) if chain else ()), [r for r in calibration if not r[3]], fitted


def _choose(
    rows: list[_Row],
    active: list[DetectorConfig],
    chains: dict[str, list[tuple[DetectorConfig, ...]]],
    grid: CalibrationGrid,
    base: MonitorConfig,
    alpha: float,
    seed: int,
    holdout: float,
    unlabelled: int,
    rewound: int,
) -> CalibrationResult:
    calibration = [r for r in rows if r[2] == "calibration"]
    n = sum(1 for r in calibration if r[0])
    budget = alpha / len(active)
    results: list[DetectorCalibration] = []
    per_episode: list[Callable[[_Row], int | None]] = []
    notes: list[str] = []
    for i, d in enumerate(active):
        d_chains, used, positions = _scored(i, d, calibration, chains, grid)
        if d.fitted and not d_chains:
            notes.append(f"{d.detector_name}: no calibration success in its profile part; not fitted")
        labelled = [(r[0], r[1], positions(r)) for r in used]
        chain_budget = budget / max(1, len(d_chains))
        d_n = sum(1 for r in used if r[0])
        allowed = allowed_false_alarms(chain_budget, d_n)
        picks = tuple(pick_chain(j, c, labelled, chain_budget, allowed, d_n) for j, c in enumerate(d_chains))
        fitting = [p for p in picks if p.position is not None]
        chosen = max(fitting, key=power_key, default=None)
        note = None
        if d_chains and allowed < 0:
            need = math.ceil(1 / chain_budget - 1 - 1e-9)
            note = (
                f"{d.detector_name}: {d_n} calibration successes are too few for alpha={alpha:g} over "
                f"{len(active)} detector(s) and {len(d_chains)} chain(s): at least {need} are needed"
            )
        elif d_chains and chosen is None:
            worst = min(
                sum(1 for ok, _, firsts in labelled if ok and firsts[j][0] is not None)
                for j in range(len(d_chains))
            )
            note = (
                f"{d.detector_name}: even its most conservative configuration exceeds the false-alarm "
                f"budget: at best {worst} of {d_n} calibration successes flagged, {allowed} allowed"
            )
        elif chosen is not None and chosen.calibration is not None and chosen.calibration.recall == 0.0:
            note = f"{d.detector_name}: dropped, its pick detects none of the calibration failures"
            chosen = None
        if note is not None:
            notes.append(note)
        results.append(DetectorCalibration(d.detector_name, d.type, budget, d_chains, picks, chosen, note))
        if chosen is not None and chosen.position is not None:
            per_episode.append(lambda row, p=positions, c=chosen: p(row)[c.chain][c.position])  # type: ignore[misc]
    kept = {r.name: r.chosen.config for r in results if r.chosen is not None and r.chosen.config is not None}
    if not kept:
        return CalibrationResult(
            alpha, seed, holdout, tuple(results), None, None, None, n, unlabelled, rewound, tuple(notes)
        )
    entries = [kept.get(d.detector_name, d.with_params(enabled=False)) for d in base.detectors]
    config = base.with_detectors(entries)

    def combined(row: _Row) -> int | None:
        fired = [f for f in (get(row) for get in per_episode) if f is not None]
        return min(fired, default=None)

    return CalibrationResult(
        alpha,
        seed,
        holdout,
        tuple(results),
        config,
        rows_metrics(calibration, combined, "calibrated (calibration split)"),
        rows_metrics([r for r in rows if r[2] == "test"], combined, "calibrated (test split)"),
        n,
        unlabelled,
        rewound,
        tuple(notes),
    )
