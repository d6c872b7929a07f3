"""The exported names stay honest: sorted, all importable, the documented API all there."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import progress_monitor

DOCUMENTED = {
    "Plan",
    "Subtask",
    "parse_plan",
    "format_plan",
    "PlanParseError",
    "ProgressMonitorError",
    "ProgressMonitor",
    "MonitorConfig",
    "Decision",
    "CountRegression",
    "TrajectoryStagnation",
    "AnyOf",
    "AllOf",
    "RewindScheduler",
    "ReverseReplay",
    "check_detector",
    "StateRecorder",
}


def test_all_is_unique_and_importable():
    names = progress_monitor.__all__
    assert len(set(names)) == len(names)
    for name in names:
        assert hasattr(progress_monitor, name), name


def test_all_is_sorted():
    def key(name: str) -> tuple[int, str]:  # constants, then classes, then the rest (isort style)
        return (0 if name.isupper() else 1 if name[0].isupper() else 2, name)

    assert list(progress_monitor.__all__) == sorted(progress_monitor.__all__, key=key)


def test_documented_api_is_exported():
    assert set(progress_monitor.__all__) >= DOCUMENTED


def test_error_hierarchy():
    assert issubclass(progress_monitor.PlanParseError, ValueError)
    assert issubclass(progress_monitor.PlanParseError, progress_monitor.ProgressMonitorError)
    assert issubclass(progress_monitor.ConfigError, progress_monitor.ProgressMonitorError)


MODULES = sorted(m.name for m in pkgutil.walk_packages(progress_monitor.__path__, prefix="progress_monitor."))


@pytest.mark.parametrize("module_name", MODULES)
def test_docstring_examples_run(module_name):
    module = importlib.import_module(module_name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
