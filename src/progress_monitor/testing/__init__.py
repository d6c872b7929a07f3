"""Property-tested monitor configurations: strategies and checks to run in your own tests.

The checks (:func:`check_monitor_properties` and the ``check_*`` functions it drives) take a
:class:`~progress_monitor.MonitorConfig` or a detector and verify what a progress monitor must
promise, for every input hypothesis generates:

- **no alarm on progress**: an episode whose count never rises, reaches a new low often enough,
  and whose planned trajectory keeps moving raises no anomaly;
- **fires on a regression**: a count that rises and stays fires within the detector's latency;
- **rewind budget**: never more rewinds than ``max_rewinds``, each exactly ``steps`` long,
  ``cooldown`` respected;
- **state round trip**: a monitor saved (through JSON) and loaded decides the rest of the episode
  exactly as the one that saved it.

The strategies (:func:`plans`, :func:`answer_texts`, :func:`count_sequences`,
:func:`progress_plans`...) need hypothesis, the ``testing`` extra (``pip install -e ".[testing]"``
from a clone). This package is never imported by ``import progress_monitor``, and the strategies
load only when first used. Example test::

    from hypothesis import given
    from progress_monitor import MonitorConfig
    from progress_monitor.testing import check_monitor_properties, check_no_alarm_on_progress, progress_plans

    CONFIG = MonitorConfig.from_file("my_config.json")

    def test_my_config_keeps_its_promises():
        check_monitor_properties(CONFIG)

    @given(progress_plans(max_plateau=12, min_move=3))
    def test_no_alarm_on_our_kind_of_progress(plans):
        check_no_alarm_on_progress(CONFIG, plans)
"""

from __future__ import annotations

from progress_monitor._lazy import lazy_exports
from progress_monitor.testing._properties import (
    ProgressBounds,
    PropertyViolation,
    check_fires_on_regression,
    check_monitor_properties,
    check_no_alarm_on_progress,
    check_rewind_budget,
    check_state_round_trip,
)

_STRATEGIES = (
    "FRAGMENTS",
    "WHITESPACE",
    "action_chunks",
    "answer_sequences",
    "answer_texts",
    "count_sequences",
    "descriptions",
    "plans",
    "points",
    "progress_plans",
    "regression_plans",
    "trajectory_sequences",
    "whitespace_runs",
)
"""Loaded from :mod:`progress_monitor.testing._strategies` on first use (they need hypothesis)."""

__all__ = [
    "ProgressBounds",
    "PropertyViolation",
    "check_fires_on_regression",
    "check_monitor_properties",
    "check_no_alarm_on_progress",
    "check_rewind_budget",
    "check_state_round_trip",
    *_STRATEGIES,
]


_, __getattr__, __dir__ = lazy_exports(__name__, dict.fromkeys(_STRATEGIES, "._strategies"), globals())
