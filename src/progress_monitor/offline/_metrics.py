"""Detection metrics over labelled episodes: precision, recall, false alarms, time to detection.

An episode is *flagged* when the detector configuration fired at least once in it. A flagged
failure is a true positive, a flagged success a false alarm. Only the first firing counts.
A *rescued* episode succeeded after a rewind of the recorded run: a firing there may be the very
alarm that saved it, so it is counted apart (``flagged_rescued``), never as a false alarm, and
rescued episodes are left out of the false-alarm rate. To measure false alarms, replay rollouts
recorded without the monitor acting.
Time to detection is measured in model queries: ``queries_to_detection`` is the number of queries
read up to and including the one that fired (first query = 1); ``queries_before_end`` is how many
queries of the failed episode came after it (how early the warning was).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["DetectionMetrics", "MetricsAccumulator", "markdown_table"]


def _ratio(numerator: int, denominator: int) -> float | None:
    return numerator / denominator if denominator else None


@dataclass(frozen=True, slots=True)
class DetectionMetrics:
    """How one detector configuration did over a set of episodes.

    Attributes:
        config: the configuration's name.
        episodes: episodes seen (labelled or not).
        successes: successful episodes.
        failures: failed episodes.
        flagged_failures: failures in which it fired (true positives).
        flagged_successes: successes in which it fired (false alarms).
        flagged_unlabelled: unlabelled episodes in which it fired.
        precision: flagged failures / all flagged labelled episodes (``None`` if none flagged).
        recall: flagged failures / failures (``None`` without failures): the detection power.
        false_alarm_rate: flagged successes / successes (``None`` without successes).
        mean_queries_to_detection: mean over flagged failures (``None`` if none).
        mean_queries_before_end: mean over flagged failures (``None`` if none).
        max_queries_to_detection: the slowest detection of a failure (``None`` if none).
        rescued: successes that followed a recorded rewind (included in ``successes``).
        flagged_rescued: rescued episodes in which it fired (not false alarms).
    """

    config: str
    episodes: int
    successes: int
    failures: int
    flagged_failures: int
    flagged_successes: int
    flagged_unlabelled: int
    precision: float | None
    recall: float | None
    false_alarm_rate: float | None
    mean_queries_to_detection: float | None
    mean_queries_before_end: float | None
    max_queries_to_detection: int | None
    rescued: int = 0
    flagged_rescued: int = 0

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {name: getattr(self, name) for name in self.__slots__}


class MetricsAccumulator:
    """Accumulates :class:`DetectionMetrics` one episode at a time, in constant memory.

    Args:
        config: the name of the configuration measured.

    Example:
        >>> acc = MetricsAccumulator("paper")
        >>> acc.add(success=False, first_detection=4, queries=10)  # fired at the 5th of 10 queries
        >>> acc.add(success=True, first_detection=None, queries=8)
        >>> m = acc.result()
        >>> m.recall, m.false_alarm_rate, m.mean_queries_to_detection, m.mean_queries_before_end
        (1.0, 0.0, 5.0, 5.0)
    """

    def __init__(self, config: str) -> None:
        self.config = config
        self._episodes = self._successes = self._failures = 0
        self._tp = self._fp = self._flagged_unlabelled = 0
        self._ttd_sum = self._lead_sum = 0
        self._ttd_max: int | None = None
        self._rescued = self._flagged_rescued = 0

    def add(
        self, *, success: bool | None, first_detection: int | None, queries: int, rescued: bool = False
    ) -> None:
        """Count one episode.

        Args:
            success: the episode's label (``None``: unlabelled).
            first_detection: 0-based index of the first query at which it fired, or ``None``.
            queries: number of queries in the episode.
            rescued: a success that followed a recorded rewind (ignored for failures).
        """
        if first_detection is not None and not 0 <= first_detection < max(queries, 1):
            raise ValueError(
                f"first_detection must be in [0, queries) = [0, {queries}), actual value: {first_detection}"
            )
        self._episodes += 1
        flagged = first_detection is not None
        if success is None:
            self._flagged_unlabelled += flagged
        elif success:
            self._successes += 1
            if rescued:
                self._rescued += 1
                self._flagged_rescued += flagged
            else:
                self._fp += flagged
        else:
            self._failures += 1
            if first_detection is not None:
                self._tp += 1
                ttd = first_detection + 1
                self._ttd_sum += ttd
                self._lead_sum += queries - ttd
                self._ttd_max = ttd if self._ttd_max is None else max(self._ttd_max, ttd)

    def result(self) -> DetectionMetrics:
        """The metrics of the episodes added so far."""
        tp, fp = self._tp, self._fp
        return DetectionMetrics(
            config=self.config,
            episodes=self._episodes,
            successes=self._successes,
            failures=self._failures,
            flagged_failures=tp,
            flagged_successes=fp,
            flagged_unlabelled=self._flagged_unlabelled,
            precision=_ratio(tp, tp + fp),
            recall=_ratio(tp, self._failures),
            false_alarm_rate=_ratio(fp, self._successes - self._rescued),
            mean_queries_to_detection=_ratio(self._ttd_sum, tp),
            mean_queries_before_end=_ratio(self._lead_sum, tp),
            max_queries_to_detection=self._ttd_max,
            rescued=self._rescued,
            flagged_rescued=self._flagged_rescued,
        )


def _cell(value: float | int | None, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}f}"


def markdown_table(metrics: list[DetectionMetrics]) -> str:
    """``metrics`` as a GitHub-flavoured markdown table, one row per configuration.

    ``false alarms`` is the rate over successes without a recorded rewind; ``rescued (flagged)``
    counts the successes that followed a recorded rewind, and those it fired on.

    Example:
        >>> acc = MetricsAccumulator("paper"); acc.add(success=True, first_detection=0, queries=3)
        >>> print(markdown_table([acc.result()]).splitlines()[2])
        | paper | 1 | 1 | 0 | 0.000 | - | 1.000 | - | - | 0 (0) |
    """
    head = (
        "| config | episodes | successes | failures | precision | recall | false alarms "
        "| queries to detection | queries before end | rescued (flagged) |"
    )
    rows = [head, "|" + "---|" * 10]
    for m in metrics:
        rows.append(
            f"| {m.config} | {m.episodes} | {m.successes} | {m.failures} | {_cell(m.precision)} "
            f"| {_cell(m.recall)} | {_cell(m.false_alarm_rate)} | {_cell(m.mean_queries_to_detection, 1)} "
            f"| {_cell(m.mean_queries_before_end, 1)} | {m.rescued} ({m.flagged_rescued}) |"
        )
    return "\n".join(rows)
