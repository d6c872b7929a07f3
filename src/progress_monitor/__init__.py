"""progress_monitor: progress awareness and rewind recovery for vision-language-action policies.

Read the plan a policy writes at each query (remaining subtasks with goal points, a planned gripper
trajectory), detect when progress regresses or stalls, and recover by rewinding::

    from progress_monitor import ProgressMonitor

    monitor = ProgressMonitor.from_preset("paper")
    monitor.reset("put the bowl on the plate")
    decision = monitor.step(model_answer_text)
    next_instruction = decision.instruction

The core is pure Python (pydantic for configs); it never imports torch, a simulator or a tokenizer.
Every name loads on first use (a module ``__getattr__``), so ``import progress_monitor`` is quick
and a process that only parses answers never builds the pydantic config models.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any, Final

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time the names load lazily
    from progress_monitor.actions import ActionDecoder
    from progress_monitor.adapters import MonitoredLeRobotPolicy, MonitoredPolicy
    from progress_monitor.broker import ChunkBroker, QueryInfo
    from progress_monitor.config import (
        CountRegressionConfig,
        MonitorConfig,
        RewindConfig,
        TrajectoryStagnationConfig,
    )
    from progress_monitor.detectors import (
        DETECTORS,
        AllOf,
        Anomaly,
        AnyOf,
        CountConfidence,
        CountConfidenceConfig,
        CountRegression,
        DebouncedCountRegression,
        DebouncedCountRegressionConfig,
        Detector,
        DetectorCheckError,
        DetectorConfig,
        ProgressStall,
        ProgressStallConfig,
        TrajectoryStagnation,
        check_detector,
    )
    from progress_monitor.errors import (
        ConfigError,
        PlanError,
        PlanParseError,
        ProgressMonitorError,
        StateError,
    )
    from progress_monitor.formatter import format_plan
    from progress_monitor.monitor import Decision, ProgressMonitor
    from progress_monitor.offline import CalibrationGrid, LogFormatError, RolloutLogWriter, iter_episodes
    from progress_monitor.offline.calibrate import calibrate  # the function, not its module
    from progress_monitor.parser import parse_plan
    from progress_monitor.plan import Plan, Point, Subtask
    from progress_monitor.presets import PRESETS
    from progress_monitor.recorder import Reading, StateRecorder
    from progress_monitor.recovery import ReverseReplay
    from progress_monitor.rewind import REWIND_INSTRUCTION, RewindScheduler

__version__ = "0.1.0"

__all__ = [
    "DETECTORS",
    "PRESETS",
    "REWIND_INSTRUCTION",
    "ActionDecoder",
    "AllOf",
    "Anomaly",
    "AnyOf",
    "CalibrationGrid",
    "ChunkBroker",
    "ConfigError",
    "CountConfidence",
    "CountConfidenceConfig",
    "CountRegression",
    "CountRegressionConfig",
    "DebouncedCountRegression",
    "DebouncedCountRegressionConfig",
    "Decision",
    "Detector",
    "DetectorCheckError",
    "DetectorConfig",
    "LogFormatError",
    "MonitorConfig",
    "MonitoredLeRobotPolicy",
    "MonitoredPolicy",
    "Plan",
    "PlanError",
    "PlanParseError",
    "Point",
    "ProgressMonitor",
    "ProgressMonitorError",
    "ProgressStall",
    "ProgressStallConfig",
    "QueryInfo",
    "Reading",
    "ReverseReplay",
    "RewindConfig",
    "RewindScheduler",
    "RolloutLogWriter",
    "StateError",
    "StateRecorder",
    "Subtask",
    "TrajectoryStagnation",
    "TrajectoryStagnationConfig",
    "__version__",
    "calibrate",
    "check_detector",
    "format_plan",
    "iter_episodes",
    "parse_plan",
]

_HOMES: Final = {
    "ActionDecoder": "progress_monitor.actions",
    "AllOf": "progress_monitor.detectors",
    "Anomaly": "progress_monitor.detectors",
    "AnyOf": "progress_monitor.detectors",
    "CalibrationGrid": "progress_monitor.offline",
    "ChunkBroker": "progress_monitor.broker",
    "ConfigError": "progress_monitor.errors",
    "CountConfidence": "progress_monitor.detectors",
    "CountConfidenceConfig": "progress_monitor.detectors",
    "CountRegression": "progress_monitor.detectors",
    "CountRegressionConfig": "progress_monitor.config",
    "DETECTORS": "progress_monitor.detectors",
    "DebouncedCountRegression": "progress_monitor.detectors",
    "DebouncedCountRegressionConfig": "progress_monitor.detectors",
    "Decision": "progress_monitor.monitor",
    "Detector": "progress_monitor.detectors",
    "DetectorCheckError": "progress_monitor.detectors",
    "DetectorConfig": "progress_monitor.detectors",
    "LogFormatError": "progress_monitor.offline",
    "MonitorConfig": "progress_monitor.config",
    "MonitoredLeRobotPolicy": "progress_monitor.adapters",
    "MonitoredPolicy": "progress_monitor.adapters",
    "PRESETS": "progress_monitor.presets",
    "Plan": "progress_monitor.plan",
    "PlanError": "progress_monitor.errors",
    "PlanParseError": "progress_monitor.errors",
    "Point": "progress_monitor.plan",
    "ProgressMonitor": "progress_monitor.monitor",
    "ProgressMonitorError": "progress_monitor.errors",
    "ProgressStall": "progress_monitor.detectors",
    "ProgressStallConfig": "progress_monitor.detectors",
    "QueryInfo": "progress_monitor.broker",
    "REWIND_INSTRUCTION": "progress_monitor.rewind",
    "Reading": "progress_monitor.recorder",
    "ReverseReplay": "progress_monitor.recovery",
    "RewindConfig": "progress_monitor.config",
    "RewindScheduler": "progress_monitor.rewind",
    "RolloutLogWriter": "progress_monitor.offline",
    "StateError": "progress_monitor.errors",
    "StateRecorder": "progress_monitor.recorder",
    "Subtask": "progress_monitor.plan",
    "TrajectoryStagnation": "progress_monitor.detectors",
    "TrajectoryStagnationConfig": "progress_monitor.config",
    "calibrate": "progress_monitor.offline.calibrate",
    "check_detector": "progress_monitor.detectors",
    "format_plan": "progress_monitor.formatter",
    "iter_episodes": "progress_monitor.offline",
    "parse_plan": "progress_monitor.parser",
}
"""The submodule that defines each exported name."""


_SUBMODULES: Final = frozenset(
    {"actions", "adapters", "broker", "config", "detectors", "errors", "formatter", "monitor", "offline",
     "parser", "plan", "presets", "recorder", "recovery", "rewind"}
)  # fmt: skip
"""Submodules the package imported eagerly before: ``progress_monitor.offline`` still works bare."""


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is not None:
        value = getattr(importlib.import_module(home), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
