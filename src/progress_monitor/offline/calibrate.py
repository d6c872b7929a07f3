"""Calibration: pick detector parameters whose false-alarm rate on successes is at most ``alpha``.

The method (stated with its assumptions in ``docs/detectors.md``) is split-conformal over a
fixed, ordered family of configurations:

1. The grid is turned, before any data is seen, into *chains*: one per count ``confirm`` value
   (the only parameter under which firing is not monotone). Each chain starts at the most
   conservative corner (largest windows, smallest tolerance) and relaxes one parameter a notch at
   a time, round robin, down to the least conservative corner.
2. Every labelled episode is assigned to the calibration or the test split by a seeded hash of its
   id (``holdout`` is the test fraction), independently of its content and of the log order.
3. For a calibration success ``i`` and chain ``j`` the *score* ``s_ij`` is the position of the
   first configuration of the chain that fires on it (``inf`` if none does). With ``n``
   calibration successes, ``J`` chains and ``a = alpha / J``, chain ``j`` keeps the least
   conservative position ``k`` with ``#{i : s_ij <= k} <= floor(a * (n + 1)) - 1``.
4. Among the chains' picks, the one with the highest detection rate on calibration failures wins.

Guarantee: for a new successful rollout exchangeable with the calibration successes,
``P(the chosen configuration fires on it) <= alpha`` (over the draw of both).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from progress_monitor.config import MonitorConfig
from progress_monitor.errors import ConfigError
from progress_monitor.offline.logs import Episode
from progress_monitor.offline.metrics import DetectionMetrics, MetricsAccumulator
from progress_monitor.offline.replay import replay_episode

__all__ = [
    "CalibrationGrid",
    "CalibrationResult",
    "ChainPick",
    "allowed_false_alarms",
    "build_chains",
    "calibrate",
    "split_of",
]


def _values(name: str, values: Sequence[Any], minimum: float) -> tuple[Any, ...]:
    out = tuple(values)
    if not out:
        raise ConfigError(name, values, "must hold at least one value")
    for value in out:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < minimum:
            raise ConfigError(name, values, f"every value must be a number >= {minimum:g}")
    return out


@dataclass(frozen=True, slots=True)
class CalibrationGrid:
    """The parameter values searched. Each list is ordered by the search itself.

    Example:
        >>> grid = CalibrationGrid(count_windows=(3, 4), count_confirms=(2,),
        ...                        stagnation_windows=(6, 8), stagnation_tolerances=(0, 2))
        >>> [(c.count.window, c.stagnation.window, c.stagnation.tolerance)
        ...  for c in build_chains(grid, MonitorConfig())[0]]
        [(4, 8, 0.0), (3, 8, 0.0), (3, 6, 0.0), (3, 6, 2.0)]
    """

    count_windows: tuple[int, ...] = (3, 4, 5, 6, 8)
    count_confirms: tuple[int, ...] = (2,)
    stagnation_windows: tuple[int, ...] = (4, 6, 8, 10, 12, 16)
    stagnation_tolerances: tuple[float, ...] = (0.0, 1.0, 2.0, 4.0, 8.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "count_windows", _values("count_windows", self.count_windows, 2))
        object.__setattr__(self, "count_confirms", _values("count_confirms", self.count_confirms, 1))
        object.__setattr__(
            self, "stagnation_windows", _values("stagnation_windows", self.stagnation_windows, 2)
        )
        tolerances = _values("stagnation_tolerances", self.stagnation_tolerances, 0)
        object.__setattr__(self, "stagnation_tolerances", tuple(float(t) for t in tolerances))


def build_chains(grid: CalibrationGrid, base: MonitorConfig) -> list[tuple[MonitorConfig, ...]]:
    """The ordered chains of configurations searched, most conservative first (see the module).

    Only the detectors enabled in ``base`` are varied; everything else is kept from ``base``.

    Raises:
        ConfigError: a ``confirm`` value leaves no valid count window.
    """
    count_on, stag_on = base.count.enabled, base.stagnation.enabled
    confirms = sorted(set(grid.count_confirms)) if count_on else [base.count.confirm]
    chains = []
    for confirm in confirms:
        windows = sorted({w for w in grid.count_windows if w >= confirm + 1}, reverse=True)
        if count_on and not windows:
            raise ConfigError(
                "count_windows", grid.count_windows, f"no window >= confirm + 1 = {confirm + 1}"
            )
        dims: list[tuple[str, list[Any]]] = []
        if count_on:
            dims.append(("count.window", windows))
        if stag_on:
            dims.append(("stagnation.window", sorted(set(grid.stagnation_windows), reverse=True)))
            dims.append(("stagnation.tolerance", sorted(set(grid.stagnation_tolerances))))
        position = [0] * len(dims)
        chain = [_config(base, confirm, dims, position)]
        while any(p < len(values) - 1 for p, (_, values) in zip(position, dims, strict=True)):
            for d, (_, values) in enumerate(dims):
                if position[d] < len(values) - 1:
                    position[d] += 1
                    chain.append(_config(base, confirm, dims, position))
        chains.append(tuple(chain))
    return chains


def _config(
    base: MonitorConfig, confirm: int, dims: list[tuple[str, list[Any]]], position: list[int]
) -> MonitorConfig:
    data = base.model_dump()
    data["count"]["confirm"] = confirm
    for (name, values), p in zip(dims, position, strict=True):
        section, key = name.split(".")
        data[section][key] = values[p]
    return MonitorConfig.model_validate(data)  # type: ignore[no-any-return]


def allowed_false_alarms(alpha: float, n: int) -> int:
    """``floor(alpha * (n + 1)) - 1``: false alarms allowed on ``n`` calibration successes (-1: none fits).

    Example:
        >>> allowed_false_alarms(0.1, 19), allowed_false_alarms(0.1, 8), allowed_false_alarms(0.1, 9)
        (1, -1, 0)
    """
    return math.floor(alpha * (n + 1) + 1e-12) - 1


def split_of(episode_id: str, seed: int, holdout: float) -> str:
    """``"test"`` or ``"calibration"``: a seeded hash of the id, so the split ignores content and order."""
    digest = hashlib.sha256(f"{seed}:{episode_id}".encode()).digest()
    return "test" if int.from_bytes(digest[:8], "big") / 2**64 < holdout else "calibration"


@dataclass(frozen=True, slots=True)
class ChainPick:
    """What calibration chose on one chain.

    Attributes:
        chain: the chain's index.
        budget: its share of alpha (``alpha / chains``).
        allowed: false alarms allowed on the calibration successes.
        position: the chosen position in the chain (``None``: none fits the budget).
        config: the chosen configuration (``None``: none fits).
        calibration_false_alarms: calibration successes whose score is <= the chosen position.
        calibration: metrics of the chosen configuration on the calibration split.
    """

    chain: int
    budget: float
    allowed: int
    position: int | None
    config: MonitorConfig | None
    calibration_false_alarms: int
    calibration: DetectionMetrics | None


@dataclass(frozen=True, slots=True)
class CalibrationResult:
    """The outcome of :func:`calibrate`.

    Attributes:
        alpha: the false-alarm level asked for.
        seed: the split seed.
        holdout: the test fraction.
        chains: every chain, as searched.
        picks: what each chain chose.
        chosen: the winning pick, or ``None`` if no configuration fits the budget.
        test: metrics of the chosen configuration on the test split (``None`` without a choice).
        calibration_successes: ``n``.
        unlabelled: episodes skipped for want of a label.
    """

    alpha: float
    seed: int
    holdout: float
    chains: tuple[tuple[MonitorConfig, ...], ...]
    picks: tuple[ChainPick, ...]
    chosen: ChainPick | None
    test: DetectionMetrics | None
    calibration_successes: int
    unlabelled: int
    notes: tuple[str, ...] = field(default=())

    @property
    def config(self) -> MonitorConfig | None:
        """The chosen configuration, or ``None``."""
        return None if self.chosen is None else self.chosen.config

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary."""

        def pick(p: ChainPick) -> dict[str, Any]:
            return {
                "chain": p.chain,
                "budget": p.budget,
                "allowed_false_alarms": p.allowed,
                "position": p.position,
                "calibration_false_alarms": p.calibration_false_alarms,
                "config": None if p.config is None else p.config.model_dump(mode="json"),
                "calibration": None if p.calibration is None else p.calibration.to_dict(),
            }

        return {
            "alpha": self.alpha,
            "seed": self.seed,
            "holdout": self.holdout,
            "calibration_successes": self.calibration_successes,
            "unlabelled": self.unlabelled,
            "chain_lengths": [len(c) for c in self.chains],
            "picks": [pick(p) for p in self.picks],
            "chosen": None if self.chosen is None else pick(self.chosen),
            "test": None if self.test is None else self.test.to_dict(),
            "notes": list(self.notes),
        }


# Per labelled episode: its label, its query count and, per chain, the first firing of each config.
_Row = tuple[bool, int, tuple[tuple[int | None, ...], ...]]


def calibrate(
    episodes: Iterable[Episode],
    alpha: float,
    *,
    base: MonitorConfig | None = None,
    grid: CalibrationGrid | None = None,
    holdout: float = 0.3,
    seed: int = 0,
    on_episode: Callable[[Episode], None] | None = None,
) -> CalibrationResult:
    """Choose a configuration whose false-alarm rate on successful rollouts is at most ``alpha``.

    Episodes stream: each is replayed once under every configuration of every chain, and only a
    few integers per episode are kept (its label, length and first firing per configuration).

    Args:
        episodes: labelled episodes (unlabelled ones are counted and skipped).
        alpha: the false-alarm level, in (0, 1).
        base: the configuration whose other settings are kept (default: ``MonitorConfig()``).
        grid: the parameter values searched.
        holdout: the fraction of episodes held out as the test split, in [0, 1).
        seed: the split seed.
        on_episode: called after each episode (progress display).

    Example:
        >>> from progress_monitor import Plan
        >>> from progress_monitor.offline.logs import Episode, QueryRecord
        >>> def ep(i, counts, ok):
        ...     qs = tuple(QueryRecord(q, None, None, None, Plan(count=c), None, False)
        ...                for q, c in enumerate(counts))
        ...     return Episode(f"ep{i}", "-", "rollout", "t", ok, None, qs)
        >>> eps = [ep(i, [2, 2, 1, 1], True) for i in range(19)] + [ep(99, [1, 2, 2, 2], False)]
        >>> result = calibrate(eps, 0.1, holdout=0.0)
        >>> result.chosen.calibration.recall, result.chosen.calibration.false_alarm_rate
        (1.0, 0.0)
    """
    if not 0 < alpha < 1:
        raise ConfigError("alpha", alpha, "must be in (0, 1)")
    if not 0 <= holdout < 1:
        raise ConfigError("holdout", holdout, "must be in [0, 1)")
    base = MonitorConfig() if base is None else base
    grid = CalibrationGrid() if grid is None else grid
    chains = build_chains(grid, base)
    names = {f"{j}:{k}": cfg for j, chain in enumerate(chains) for k, cfg in enumerate(chain)}
    rows: dict[str, list[_Row]] = {"calibration": [], "test": []}
    unlabelled = 0
    for episode in episodes:
        if episode.success is not None:
            replayed = replay_episode(episode, names, first_only=True)
            firsts = tuple(
                tuple(_index(replayed.first(f"{j}:{k}")) for k in range(len(chain)))
                for j, chain in enumerate(chains)
            )
            rows[split_of(episode.episode_id, seed, holdout)].append(
                (episode.success, len(episode.queries), firsts)
            )
        else:
            unlabelled += 1
        if on_episode is not None:
            on_episode(episode)
    calibration = rows["calibration"]
    n = sum(1 for success, _, _ in calibration if success)
    budget = alpha / len(chains)
    allowed = allowed_false_alarms(budget, n)
    picks = tuple(_pick(j, chain, calibration, budget, allowed) for j, chain in enumerate(chains))
    fitting = [p for p in picks if p.position is not None]
    chosen = max(fitting, key=_power_key, default=None)
    test = None
    if chosen is not None and chosen.position is not None:
        test = _metrics(rows["test"], chosen.chain, chosen.position, "test")
    notes = []
    if allowed < 0:
        notes.append(
            f"{n} calibration successes are too few for alpha={alpha:g} over {len(chains)} chain(s): "
            f"at least {math.ceil(1 / budget - 1 - 1e-9)} are needed"
        )
    elif chosen is None:
        worst = min(
            sum(1 for success, _, firsts in calibration if success and firsts[j][0] is not None)
            for j in range(len(chains))
        )
        notes.append(
            f"even the most conservative configuration of every chain exceeds the false-alarm budget: "
            f"at best {worst} of {n} calibration successes flagged, {allowed} allowed"
        )
    return CalibrationResult(
        alpha, seed, holdout, tuple(chains), picks, chosen, test, n, unlabelled, tuple(notes)
    )


def _index(firing: Any) -> int | None:
    return None if firing is None else int(firing.index)


def _score(firsts: tuple[int | None, ...]) -> float:
    return next((k for k, first in enumerate(firsts) if first is not None), math.inf)


def _metrics(rows: list[_Row], chain: int, position: int, name: str) -> DetectionMetrics:
    acc = MetricsAccumulator(name)
    for success, queries, firsts in rows:
        acc.add(success=success, first_detection=firsts[chain][position], queries=queries)
    return acc.result()


def _pick(
    j: int, chain: tuple[MonitorConfig, ...], rows: list[_Row], budget: float, allowed: int
) -> ChainPick:
    scores = sorted(_score(firsts[j]) for success, _, firsts in rows if success)
    position = None
    alarms = 0
    for k in range(len(chain)):
        count = sum(1 for s in scores if s <= k)
        if count > allowed:
            break
        position, alarms = k, count
    if position is None:
        return ChainPick(j, budget, allowed, None, None, 0, None)
    return ChainPick(
        j,
        budget,
        allowed,
        position,
        chain[position],
        alarms,
        _metrics(rows, j, position, f"chain {j}[{position}]"),
    )


def _power_key(pick: ChainPick) -> tuple[float, float, int]:
    m = pick.calibration
    recall = m.recall if m is not None and m.recall is not None else 0.0
    speed = (
        m.mean_queries_to_detection if m is not None and m.mean_queries_to_detection is not None else math.inf
    )
    return (recall, -speed, -pick.chain)
