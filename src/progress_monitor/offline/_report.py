"""The replay report: each firing with what the episode did, the missed failures, the metrics.

Used by ``progress-monitor replay``; streams, holding per configuration only counters, the ids of
the missed failures and the few episodes kept for the timeline plot.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Final

from progress_monitor.offline._metrics import DetectionMetrics, MetricsAccumulator, markdown_table
from progress_monitor.offline._replay import EpisodeReplay

__all__ = ["ReplayReport", "firing_lines"]

_OUTCOME: Final = {
    "detected": "episode failed: detected",
    "false alarm": "episode succeeded: false alarm",
    "rescued": "episode succeeded after the recorded rewind at query {rewind}: rescued, not a false alarm",
    "unlabelled": "episode unlabelled",
}
_MAX_LISTED: Final = 20
RESCUED_NOTE: Final = (
    "rescued: successes after a rewind of the recorded run; a firing there is not counted as a "
    "false alarm. Measure false alarms on rollouts recorded without the monitor acting."
)


def firing_lines(result: EpisodeReplay, mode: str = "first") -> list[str]:
    """One line per firing (``mode`` ``"first"`` or ``"all"``), ending with what it was.

    Example:
        >>> from progress_monitor.offline._replay import Firing
        >>> fired = {"paper": (Firing(4, 4, 32, "count_regression", "rose"),)}
        >>> r = EpisodeReplay("ep3", "-", None, False, 9, (), fired)
        >>> firing_lines(r)
        ['ep3 [paper] fired at query 4, env step 32: count_regression: rose -> episode failed: detected']
    """
    lines = []
    rewind = result.rewinds[0] if result.rewinds else None
    for name, firings in result.firings.items():
        if not firings:
            continue
        said = _OUTCOME[result.outcome(name)].format(rewind=rewind)
        for firing in firings if mode == "all" else firings[:1]:
            step = "" if firing.env_step is None else f", env step {firing.env_step}"
            lines.append(
                f"{result.episode_id} [{name}] fired at query {firing.query}{step}: "
                f"{firing.detector}: {firing.reason} -> {said}"
            )
    return lines


class ReplayReport:
    """Accumulates a replay, one episode at a time.

    Args:
        configs: the configuration names, in order; the first one decides which episodes are
            kept for the plot (its false alarms and misses first).
        plot_episodes: episodes to keep for the plot (0: none).
    """

    def __init__(self, configs: Iterable[str], *, plot_episodes: int = 0) -> None:
        self.names = list(configs)
        self.metrics = {name: MetricsAccumulator(name) for name in self.names}
        self.missed: dict[str, list[str]] = {name: [] for name in self.names}
        self.failures = dict.fromkeys(self.names, 0)
        self.episodes = 0
        self._plot_episodes = plot_episodes
        self._errors: list[EpisodeReplay] = []
        self._others: list[EpisodeReplay] = []

    def add(self, result: EpisodeReplay) -> None:
        """Count one replayed episode."""
        self.episodes += 1
        for name, acc in self.metrics.items():
            first = result.first(name)
            acc.add(
                success=result.success,
                first_detection=None if first is None else first.index,
                queries=result.queries,
                rescued=result.rescued,
            )
            self.failures[name] += result.success is False
            if result.outcome(name) == "missed":
                self.missed[name].append(result.episode_id)
        if self.names:
            wrong = result.outcome(self.names[0]) in ("missed", "false alarm")
            pile = self._errors if wrong else self._others
            if len(pile) < self._plot_episodes:
                pile.append(result)

    def results(self) -> list[DetectionMetrics]:
        """The metrics of every configuration."""
        return [acc.result() for acc in self.metrics.values()]

    def missed_lines(self) -> list[str]:
        """One line per configuration that missed failures, naming them (at most 20 ids)."""
        lines = []
        for name, ids in self.missed.items():
            if ids:
                more = f" and {len(ids) - _MAX_LISTED} more" if len(ids) > _MAX_LISTED else ""
                listed = ", ".join(ids[:_MAX_LISTED]) + more
                lines.append(f"missed failures [{name}]: {len(ids)} of {self.failures[name]}: {listed}")
        return lines

    def table(self) -> str:
        """The metrics table, with the note on rescued episodes when there are any."""
        results = self.results()
        note = "\n" + RESCUED_NOTE if any(m.rescued for m in results) else ""
        return markdown_table(results) + note

    def shown(self) -> list[EpisodeReplay]:
        """The episodes for the timeline: the first config's false alarms and misses first."""
        return (self._errors + self._others)[: self._plot_episodes]
