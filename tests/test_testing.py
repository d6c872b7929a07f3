"""The public progress_monitor.testing: its checks pass on our presets and catch what they promise to
catch; its strategies honour their bounds; it loads hypothesis only when a strategy is used."""

from __future__ import annotations

import itertools
import pathlib
import subprocess
import sys

import pytest
from hypothesis import given, settings

from progress_monitor import (
    CountRegression,
    MonitorConfig,
    Plan,
    ProgressStall,
    TrajectoryStagnation,
)
from progress_monitor.detectors import DETECTORS, TimeBudget
from progress_monitor.testing import (
    ProgressBounds,
    PropertyViolation,
    check_fires_on_regression,
    check_monitor_properties,
    check_no_alarm_on_progress,
    check_state_round_trip,
    progress_plans,
)

ROOT = pathlib.Path(__file__).resolve().parents[1]

CONFIGS = {
    "paper": MonitorConfig.preset("paper"),
    "sprvla": MonitorConfig.preset("sprvla"),
    "all-new": MonitorConfig(
        detectors=[
            {"type": "debounced_count_regression", "smooth": 5},
            {"type": "trajectory_stagnation", "tolerance": 3.5},
            {"type": "progress_stall", "thresholds": {"1": 25}, "default": 30},
            {"type": "count_confidence", "threshold": 0.4, "drop": 0.5},
        ],
        rewind={"max_rewinds": 1, "cooldown": 2, "steps": 2},
    ),
    "debounced-stall": MonitorConfig(
        detectors=[
            {"type": "progress_stall", "thresholds": {"2": 8, "1": 5, "0": 1}, "default": 9, "confirm": 3}
        ]
    ),
    **{f"only-{name}": MonitorConfig(detectors=[{"type": name}]) for name in DETECTORS},
}


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_our_presets_and_detectors_keep_every_promise(name):
    report = check_monitor_properties(CONFIGS[name], max_examples=60)
    assert report["no_alarm_on_progress"] == "passed"
    assert report["rewind_budget"] == report["state_round_trip"] == "passed"
    applies = name in {
        "paper",
        "sprvla",
        "all-new",
        "only-count_regression",
        "only-debounced_count_regression",
    }
    assert (report["fires_on_regression"] == "passed") is applies, report


def test_reasons_when_a_property_does_not_apply():
    report = check_monitor_properties(MonitorConfig(detectors=[{"type": "progress_stall"}]), max_examples=5)
    assert report["fires_on_regression"] == (
        "not applicable: no enabled detector promises to fire on a count regression"
    )
    report = check_monitor_properties(TrajectoryStagnation(), max_examples=5)
    assert (
        report["fires_on_regression"]
        == "not applicable: give regression=(settle, within, rise) for a detector"
    )
    assert report["rewind_budget"] == "not applicable: a detector has no rewind settings"


@pytest.mark.parametrize(
    ("target", "kwargs", "message"),
    [
        (TimeBudget(10), {}, "fired on an episode that makes progress"),
        (ProgressStall(default=3), {}, "fired on an episode that makes progress"),
        (TrajectoryStagnation(window=3, tolerance=30), {}, "fired on an episode that makes progress"),
        (
            CountRegression(rise=3),
            {"regression": (4, 2, 1)},
            "and stayed, but nothing fired within 2 queries",
        ),
    ],
    ids=["time-budget", "stall", "loose-stagnation", "rise-too-large"],
)
def test_the_checks_catch_a_broken_promise(target, kwargs, message):
    with pytest.raises(PropertyViolation, match=message):
        check_monitor_properties(target, max_examples=100, **kwargs)


class ForgetfulSave:
    """Saves nothing: a resumed monitor decides differently."""

    name = "forgetful"

    def __init__(self):
        self.inner = CountRegression()

    def update(self, step, plan):
        return self.inner.update(step, plan)

    def reset(self):
        self.inner.reset()

    def state_dict(self):
        return {}

    def load_state_dict(self, state):
        pass


def test_the_round_trip_check_catches_a_state_that_is_not_saved():
    plans = [Plan(count=c) for c in [1, 1, 2, 2, 2]]
    check_state_round_trip(CountRegression(), plans, 3)
    with pytest.raises(
        PropertyViolation, match="after a state round trip at query 3 the decision of query 3"
    ):
        check_state_round_trip(ForgetfulSave(), plans, 3)


def test_direct_checks_name_the_query():
    config = MonitorConfig.preset("paper")
    with pytest.raises(PropertyViolation, match="fired at query 2, before the count rose at query 4"):
        check_fires_on_regression(config, [Plan(count=c) for c in [1, 2, 2, 2, 3, 3]], 4, 2)
    with pytest.raises(
        PropertyViolation, match=r"fired on an episode that makes progress, at query 2: count_regression"
    ):
        check_no_alarm_on_progress(config, [Plan(count=c) for c in [1, 2, 2]])


def test_bounds_come_from_the_config():
    config = MonitorConfig(
        detectors=[
            {"type": "count_regression", "drop": 3},
            {"type": "trajectory_stagnation", "tolerance": 2.5},
            {"type": "progress_stall", "thresholds": {"1": 9}, "default": 12},
            {"type": "time_budget", "queries": 40},
            {"type": "progress_stall", "name": "off", "default": 2, "enabled": False},
        ]
    )
    assert ProgressBounds.of(config) == ProgressBounds(
        max_plateau=9, max_queries=40, min_move=3, max_decrease=1
    )
    sprvla = MonitorConfig(detectors=[{"type": "count_regression", "drop": 1}])
    assert ProgressBounds.of(sprvla).max_decrease == 0


@settings(max_examples=150)
@given(progress_plans(max_plateau=4, max_queries=30, min_move=5))
def test_progress_plans_honour_their_bounds(plans):
    assert len(plans) <= 30
    readings = [p for p in plans if p is not None]
    counts = [p.count for p in readings]
    assert all(b in (a, a - 1) for a, b in itertools.pairwise(counts))
    runs = {}
    for c in counts:
        runs[c] = runs.get(c, 0) + 1
    assert all(n <= 4 for n in runs.values())
    for a, b in itertools.pairwise(readings):
        assert abs(a.trajectory[0].x - b.trajectory[0].x) >= 5


def test_strategies_load_hypothesis_lazily_and_say_what_to_install():
    code = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] == 'hypothesis':
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import progress_monitor, progress_monitor.testing
from progress_monitor.testing import check_no_alarm_on_progress
assert 'progress_monitor.testing' not in progress_monitor.__dict__.get('__all__', [])
try:
    progress_monitor.testing.plans
except ImportError as err:
    print(err)
"""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    from progress_monitor._extras import install_hint

    assert result.stdout == f"progress_monitor.testing needs hypothesis: {install_hint('testing')}\n"


def test_importing_the_core_does_not_import_the_testing_package():
    code = (
        "import sys, progress_monitor; "
        "print('progress_monitor.testing' in sys.modules, 'hypothesis' in sys.modules)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert result.stdout.split() == ["False", "False"], result.stderr


def test_the_example_test_for_users_passes():
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            str(ROOT / "examples/test_my_monitor_config.py"),
        ],
        capture_output=True,
        text=True,
        check=False,
        cwd=ROOT,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "3 passed" in result.stdout
