"""The conformal pick on one chain, and what calibration reports per detector.

Split out of :mod:`progress_monitor.offline._calibrate`, which streams the episodes and combines
the picks; the rule itself is stated there and in ``docs/detectors.md``.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from progress_monitor.detectors._spec import DetectorConfig
from progress_monitor.offline._metrics import DetectionMetrics, MetricsAccumulator

__all__ = [
    "ChainPick",
    "DetectorCalibration",
    "allowed_false_alarms",
    "first_of",
    "pick_chain",
    "power_key",
    "rows_metrics",
    "split_of",
]

# Per episode: its label, its query count, and per chain the first firing of each position.
Labelled = tuple[bool, int, tuple[tuple[int | None, ...], ...]]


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


def first_of(firing: Any) -> int | None:
    """The episode position of a replay :class:`~progress_monitor.offline.Firing`, or ``None``."""
    return None if firing is None else int(firing.index)


@dataclass(frozen=True, slots=True)
class ChainPick:
    """What calibration chose on one chain.

    Attributes:
        chain: the chain's index (within its detector).
        budget: its share of alpha.
        allowed: false alarms allowed on the calibration successes.
        position: the chosen position in the chain (``None``: none fits the budget).
        config: the chosen detector settings (``None``: none fits).
        calibration_false_alarms: calibration successes whose score is <= the chosen position.
        calibration: metrics of the chosen settings alone on the episodes scored.
        successes: the calibration successes scored (fewer for a fitted detector: its profile is left out).
    """

    chain: int
    budget: float
    allowed: int
    position: int | None
    config: DetectorConfig | None
    calibration_false_alarms: int
    calibration: DetectionMetrics | None
    successes: int = 0

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {
            "chain": self.chain,
            "budget": self.budget,
            "allowed_false_alarms": self.allowed,
            "position": self.position,
            "calibration_false_alarms": self.calibration_false_alarms,
            "successes": self.successes,
            "config": None if self.config is None else self.config.model_dump(mode="json"),
            "calibration": None if self.calibration is None else self.calibration.to_dict(),
        }


@dataclass(frozen=True, slots=True)
class DetectorCalibration:
    """What calibration did for one detector.

    Attributes:
        name: the detector's name.
        type: its registry type.
        budget: its share of alpha (``alpha / detectors``), split again over its chains.
        chains: its chains, as searched (for a fitted detector, the one chain fitted).
        picks: what each chain chose.
        chosen: the pick kept, or ``None`` (nothing fits, or it detects no calibration failure).
        note: why it was not kept, or ``None``.
    """

    name: str
    type: str
    budget: float
    chains: tuple[tuple[DetectorConfig, ...], ...]
    picks: tuple[ChainPick, ...]
    chosen: ChainPick | None
    note: str | None = None

    @property
    def included(self) -> bool:
        """Whether the detector is in the calibrated configuration."""
        return self.chosen is not None and self.chosen.config is not None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {
            "name": self.name,
            "type": self.type,
            "budget": self.budget,
            "chain_lengths": [len(c) for c in self.chains],
            "picks": [p.to_dict() for p in self.picks],
            "chosen": None if self.chosen is None else self.chosen.chain,
            "note": self.note,
        }


def rows_metrics(
    rows: Iterable[Sequence[Any]], first: Callable[[Any], int | None], name: str
) -> DetectionMetrics:
    """Metrics over rows ``(success, queries, ...)`` whose first firing ``first(row)`` gives."""
    acc = MetricsAccumulator(name)
    for row in rows:
        acc.add(success=row[0], first_detection=first(row), queries=row[1])
    return acc.result()


def _score(firsts: tuple[int | None, ...]) -> float:
    return next((k for k, first in enumerate(firsts) if first is not None), math.inf)


def pick_chain(
    j: int,
    chain: tuple[DetectorConfig, ...],
    rows: list[Labelled],
    budget: float,
    allowed: int,
    successes: int,
) -> ChainPick:
    """The least conservative position of chain ``j`` whose false alarms stay within ``allowed``."""
    scores = sorted(_score(firsts[j]) for success, _, firsts in rows if success)
    position = None
    alarms = 0
    for k in range(len(chain)):
        count = sum(1 for s in scores if s <= k)
        if count > allowed:
            break
        position, alarms = k, count
    if position is None:
        return ChainPick(j, budget, allowed, None, None, 0, None, successes)
    at = position
    metrics = rows_metrics(rows, lambda row: row[2][j][at], f"chain {j}[{at}]")
    return ChainPick(j, budget, allowed, position, chain[position], alarms, metrics, successes)


def power_key(pick: ChainPick) -> tuple[float, float, int]:
    """Higher recall first, then faster detection, then the earlier chain."""
    m = pick.calibration
    recall = m.recall if m is not None and m.recall is not None else 0.0
    speed = (
        m.mean_queries_to_detection if m is not None and m.mean_queries_to_detection is not None else math.inf
    )
    return (recall, -speed, -pick.chain)
