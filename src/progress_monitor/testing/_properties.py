"""Property checks for a monitor configuration or a detector, and a runner that feeds them.

Each ``check_*`` function takes a *target* (a :class:`MonitorConfig`, or a :class:`Detector`
run inside a monitor with default settings) and one input, and raises
:class:`PropertyViolation` when the property fails; they need nothing but the core, so any test
generator can drive them. :func:`check_monitor_properties` drives all of them with hypothesis
(derandomized: the same examples on every run), deriving each property's inputs from the
config's own promises (:meth:`DetectorConfig.progress_bounds`, :meth:`regression_latency`).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from progress_monitor._config import MonitorConfig
from progress_monitor._errors import ProgressMonitorError
from progress_monitor._monitor import Decision, ProgressMonitor
from progress_monitor._plan import Plan
from progress_monitor.detectors._base import Detector

__all__ = [
    "ProgressBounds",
    "PropertyViolation",
    "check_fires_on_regression",
    "check_monitor_properties",
    "check_no_alarm_on_progress",
    "check_rewind_budget",
    "check_state_round_trip",
]

Target = MonitorConfig | Detector
_TASK = "put the bowl on the plate"


class PropertyViolation(ProgressMonitorError, AssertionError):
    """A monitor configuration or detector broke a property; the message says which and where."""


def _monitor(target: Target) -> ProgressMonitor:
    if isinstance(target, MonitorConfig):
        return ProgressMonitor(target)
    if isinstance(target, Detector):
        return ProgressMonitor(detector=copy.deepcopy(target))
    raise TypeError(f"a target must be a MonitorConfig or a Detector, actual type: {type(target).__name__}")


def _run(target: Target, plans: Sequence[Plan | None]) -> list[Decision]:
    monitor = _monitor(target)
    monitor.reset(_TASK)
    return [monitor.step(p) for p in plans]


def _counts(plans: Sequence[Plan | None]) -> list[int | None]:
    return [None if p is None else p.count for p in plans]


def check_no_alarm_on_progress(target: Target, plans: Sequence[Plan | None]) -> None:
    """An episode that makes progress (see :func:`~progress_monitor.testing.progress_plans`)
    raises no anomaly."""
    for d in _run(target, plans):
        if d.anomaly is not None:
            raise PropertyViolation(
                f"fired on an episode that makes progress, at query {d.step}: {d.anomaly.detector}: "
                f"{d.anomaly.reason} (counts {_counts(plans)})"
            )


def check_fires_on_regression(
    target: Target, plans: Sequence[Plan | None], rise_at: int, within: int
) -> None:
    """A count that rises at query ``rise_at`` and stays raises an anomaly at one of the ``within``
    queries from ``rise_at`` on, and none before."""
    decisions = _run(target, plans)
    early = [d for d in decisions[:rise_at] if d.anomaly is not None]
    if early:
        raise PropertyViolation(f"fired at query {early[0].step}, before the count rose at query {rise_at}")
    if not any(d.anomaly is not None for d in decisions[rise_at : rise_at + within]):
        raise PropertyViolation(
            f"the count rose at query {rise_at} and stayed, but nothing fired within {within} queries "
            f"(counts {_counts(plans)})"
        )


def check_rewind_budget(config: MonitorConfig, plans: Sequence[Plan | None]) -> None:
    """Whatever the answers: at most ``max_rewinds`` rewinds start; each keeps the rewind
    instruction for exactly ``steps`` queries (with ``until="home"``: for 1 to ``steps``
    queries), then the task returns; none starts within ``cooldown`` queries of the previous
    one's end."""
    r = config.rewind
    decisions = _run(config, plans)
    starts = [d.step for d in decisions if d.rewind_started]
    if r.max_rewinds is not None and len(starts) > r.max_rewinds:
        raise PropertyViolation(f"{len(starts)} rewinds started, more than max_rewinds={r.max_rewinds}")
    if r.mode == "reverse_replay":
        return
    for s in starts:
        length = next((i for i, d in enumerate(decisions[s + 1 :], 1) if not d.rewinding), None)
        if length is None:
            if len(decisions) - s - 1 > r.steps:
                raise PropertyViolation(f"the rewind started at query {s} lasted more than {r.steps} queries")
            continue  # the episode ended during the rewind
        if length > r.steps or (r.until == "steps" and length != r.steps):
            want = f"exactly {r.steps}" if r.until == "steps" else f"1 to {r.steps}"
            raise PropertyViolation(f"the rewind started at query {s} lasted {length} queries, not {want}")
        if not decisions[s].rewinding or not decisions[s + length].rewind_ended:
            raise PropertyViolation(f"the rewind started at query {s} did not end with rewind_ended")
        end = s + length
        again = [t for t in starts if end < t <= end + r.cooldown]
        if again:
            raise PropertyViolation(f"a rewind started at query {again[0]}, within cooldown={r.cooldown}")


def check_state_round_trip(target: Target, plans: Sequence[Plan | None], cut: int) -> None:
    """Saving the monitor after ``cut`` queries (through JSON) and loading it into a fresh one gives
    the same decisions for the rest of the episode."""
    cut = max(0, min(cut, len(plans)))
    full = _run(target, plans)
    first = _monitor(target)
    first.reset(_TASK)
    for p in plans[:cut]:
        first.step(p)
    second = _monitor(target)
    second.load_state_dict(json.loads(json.dumps(first.state_dict())))
    rest = [second.step(p) for p in plans[cut:]]
    if rest != full[cut:] or list(second.decisions) != full:
        bad = next(i for i, (a, b) in enumerate(zip(rest, full[cut:], strict=False)) if a != b) + cut
        raise PropertyViolation(
            f"after a state round trip at query {cut} the decision of query {bad} differs"
        )


@dataclass(frozen=True, slots=True)
class ProgressBounds:
    """What an episode must respect to count as "making progress" for a target (see
    :meth:`DetectorConfig.progress_bounds`); :meth:`of` derives it from a config."""

    max_plateau: int | None = None
    max_queries: int = 60
    min_move: int = 1
    max_decrease: int = 1

    @classmethod
    def of(cls, config: MonitorConfig, *, max_queries: int = 60) -> ProgressBounds:
        """The tightest bounds every enabled detector of ``config`` asks for."""
        bounds: dict[str, list[int]] = {}
        for d in config.detectors:
            if d.enabled:
                for key, value in d.progress_bounds().items():
                    bounds.setdefault(key, []).append(value)
        plateau = min(bounds["max_plateau"], default=None) if "max_plateau" in bounds else None
        return cls(
            max_plateau=plateau,
            max_queries=min([max_queries, *bounds.get("max_queries", [])]),
            min_move=max([1, *bounds.get("min_move", [])]),
            max_decrease=min([1, *bounds.get("max_decrease", [])]),
        )


def _regression(config: MonitorConfig, bounds: ProgressBounds) -> tuple[int, int, int] | str:
    """``(settle, within, rise)`` of the fastest count detector, or why the property does not apply."""
    if config.combine != "any":
        return "combine='all' fires only when every detector does"
    options = []
    for d in config.detectors:
        latency = d.regression_latency() if d.enabled else None
        if latency is not None:
            options.append((latency[1], latency[0], int(getattr(d, "rise", 1))))
    if not options:
        return "no enabled detector promises to fire on a count regression"
    within, settle, rise = min(options)
    longest = settle + within + 6  # regression_plans adds up to 3 queries before and after the rise
    if bounds.max_plateau is not None and longest > bounds.max_plateau:
        return (
            f"a detector fires after {bounds.max_plateau} queries at one count, "
            "before the regression can show"
        )
    if longest > bounds.max_queries:
        return f"a detector fires after {bounds.max_queries} queries, before the regression can show"
    return settle, within, rise


def check_monitor_properties(
    target: Target,
    *,
    bounds: ProgressBounds | None = None,
    regression: tuple[int, int, int] | None = None,
    max_examples: int = 100,
) -> dict[str, str]:
    """Run every property on ``target`` with hypothesis; raise :class:`PropertyViolation` on the first
    failure (hypothesis shrinks it to a minimal example first).

    Args:
        target: a :class:`MonitorConfig`, or a :class:`Detector` (run in a default monitor).
        bounds: what "making progress" means (default for a config: :meth:`ProgressBounds.of`;
            for a detector: :class:`ProgressBounds` defaults).
        regression: ``(settle, within, rise)`` for the regression property (default for a config:
            from its count detectors; for a detector: the property is not run).
        max_examples: examples per property.

    Returns:
        Property name -> ``"passed"`` or why it does not apply to ``target``.

    Example:
        >>> from progress_monitor import MonitorConfig
        >>> report = check_monitor_properties(MonitorConfig.preset("paper"), max_examples=20)
        >>> sorted(report.items())  # doctest: +NORMALIZE_WHITESPACE
        [('fires_on_regression', 'passed'), ('no_alarm_on_progress', 'passed'),
         ('rewind_budget', 'passed'), ('state_round_trip', 'passed')]
    """
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from progress_monitor.testing._strategies import answer_sequences, progress_plans, regression_plans

    config = target if isinstance(target, MonitorConfig) else None
    if bounds is None:
        bounds = ProgressBounds() if config is None else ProgressBounds.of(config)
    how = settings(
        max_examples=max_examples,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow],
    )
    report: dict[str, str] = {}
    progress = progress_plans(
        max_plateau=bounds.max_plateau,
        max_queries=bounds.max_queries,
        min_move=bounds.min_move,
        max_decrease=bounds.max_decrease,
    )
    how(given(progress)(lambda plans: check_no_alarm_on_progress(target, plans)))()
    report["no_alarm_on_progress"] = "passed"
    spec: tuple[int, int, int] | str | None = regression
    if spec is None:
        spec = (
            "give regression=(settle, within, rise) for a detector"
            if config is None
            else _regression(config, bounds)
        )
    if isinstance(spec, str):
        report["fires_on_regression"] = f"not applicable: {spec}"
    else:
        settle, within, rise = spec
        episodes = regression_plans(settle=settle, within=within, rise=rise, min_move=bounds.min_move)
        how(given(episodes)(lambda e: check_fires_on_regression(target, e[0], e[1], within)))()
        report["fires_on_regression"] = "passed"
    if config is not None:
        how(given(answer_sequences())(lambda plans: check_rewind_budget(config, plans)))()
        report["rewind_budget"] = "passed"
    else:
        report["rewind_budget"] = "not applicable: a detector has no rewind settings"
    if _saveable(target):
        how(
            given(answer_sequences(), st.integers(0, 50))(lambda p, c: check_state_round_trip(target, p, c))
        )()
        report["state_round_trip"] = "passed"
    else:
        report["state_round_trip"] = "not applicable: the detector has no state_dict()"
    return report


def _saveable(target: Any) -> bool:
    return isinstance(target, MonitorConfig) or callable(getattr(target, "state_dict", None))
