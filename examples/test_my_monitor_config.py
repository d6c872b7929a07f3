"""An example test for your own CI: the monitor configuration you ship keeps its promises.

Copy it next to your tests, point CONFIG at your config (``MonitorConfig.from_file("cfg.json")``,
e.g. the output of ``progress-monitor calibrate``), and run ``pytest``. Needs
the ``testing`` extra (``pip install -e ".[testing]"`` from a clone).
"""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from progress_monitor import MonitorConfig
from progress_monitor.testing import (
    answer_sequences,
    check_monitor_properties,
    check_no_alarm_on_progress,
    check_state_round_trip,
    progress_plans,
)

CONFIG = MonitorConfig(
    detectors=[
        {"type": "debounced_count_regression", "window": 6, "smooth": 3},
        {"type": "trajectory_stagnation", "window": 8, "tolerance": 2},
        {"type": "progress_stall", "thresholds": {"2": 20, "1": 25}, "default": 25},
    ],
    rewind={"steps": 3, "max_rewinds": 2},
)


def test_the_config_keeps_every_promise():
    """No alarm on progress, fires on a regression, rewind budget, state round trip."""
    report = check_monitor_properties(CONFIG, max_examples=50)
    assert set(report.values()) == {"passed"}, report


@given(progress_plans(max_plateau=12, min_move=3, max_queries=40))
def test_no_alarm_on_our_kind_of_progress(plans):
    """Our robot reaches each subtask within 12 queries and the planned trajectory moves >= 3 px."""
    check_no_alarm_on_progress(CONFIG, plans)


@given(answer_sequences(), st.integers(0, 50))
def test_a_saved_monitor_resumes_identically(plans, cut):
    check_state_round_trip(CONFIG, plans, cut)
