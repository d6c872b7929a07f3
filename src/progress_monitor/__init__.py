"""progress_monitor: progress awareness and rewind recovery for vision-language-action policies.

Read the plan a policy writes at each query (remaining subtasks with goal points, a planned gripper
trajectory), detect when progress regresses or stalls, and recover by rewinding::

    from progress_monitor import MonitorConfig, ProgressMonitor

    monitor = ProgressMonitor(MonitorConfig.preset("paper"))
    monitor.reset("put the bowl on the plate")
    decision = monitor.step(model_answer_text)
    next_instruction = decision.instruction

The core is pure Python (pydantic for configs); it never imports torch, a simulator or a tokenizer.
Every name loads on first use (a module ``__getattr__``), so ``import progress_monitor`` is quick
and a process that only parses answers never builds the pydantic config models.

The public API is this package's ``__all__`` and the ``__all__`` of the public subpackages
``progress_monitor.detectors``, ``.offline``, ``.adapters``, ``.testing`` and of the module
``progress_monitor.atomic`` (atomic file writes); ``progress_monitor.cli`` is the command line.
The code lives in private modules (``progress_monitor._monitor``...); the module paths of earlier
versions (``progress_monitor.monitor``...) still work and warn (:class:`DeprecationWarning`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Final

from progress_monitor._lazy import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time the names load lazily
    from progress_monitor._actions import BIN_CENTERS, N_BINS, ActionDecoder
    from progress_monitor._broker import ChunkBroker, QueryInfo
    from progress_monitor._config import (
        PRESETS,
        CountRegressionConfig,
        MonitorConfig,
        RewindConfig,
        TrajectoryStagnationConfig,
    )
    from progress_monitor._errors import (
        ConfigError,
        PlanError,
        PlanParseError,
        ProgressMonitorError,
        StateError,
    )
    from progress_monitor._extras import install_hint
    from progress_monitor._formatter import format_plan
    from progress_monitor._monitor import Decision, ProgressMonitor, build_detector
    from progress_monitor._parser import MAX_TEXT_LENGTH, parse_for_monitor, parse_plan
    from progress_monitor._plan import (
        COORD_MAX,
        DEPTH_MAX,
        MAX_COUNT,
        MAX_DESCRIPTION_LENGTH,
        MAX_OPENING,
        MAX_TRAJECTORY_POINTS,
        MIN_OPENING,
        PLAN_FIELDS,
        Plan,
        Point,
        Subtask,
        description_problem,
    )
    from progress_monitor._recorder import Reading, StateRecorder
    from progress_monitor._recovery import (
        GRIPPER_INDEX,
        GRIPPER_OPEN,
        GripperReplay,
        ReverseReplay,
        reverse_motion,
    )
    from progress_monitor._rewind import REWIND_INSTRUCTION, ReturnHome, RewindScheduler
    from progress_monitor.adapters import MonitoredLeRobotPolicy, MonitoredPolicy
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
        EmptyGrasp,
        EmptyGraspConfig,
        ProgressStall,
        ProgressStallConfig,
        TrajectoryStagnation,
        check_detector,
    )
    from progress_monitor.offline import CalibrationGrid, LogFormatError, RolloutLogWriter, iter_episodes
    from progress_monitor.offline._calibrate import calibrate

__version__ = "0.1.0"

__all__ = [
    "BIN_CENTERS",
    "COORD_MAX",
    "DEPTH_MAX",
    "DETECTORS",
    "GRIPPER_INDEX",
    "GRIPPER_OPEN",
    "MAX_COUNT",
    "MAX_DESCRIPTION_LENGTH",
    "MAX_OPENING",
    "MAX_TEXT_LENGTH",
    "MAX_TRAJECTORY_POINTS",
    "MIN_OPENING",
    "N_BINS",
    "PLAN_FIELDS",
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
    "EmptyGrasp",
    "EmptyGraspConfig",
    "GripperReplay",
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
    "ReturnHome",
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
    "build_detector",
    "calibrate",
    "check_detector",
    "description_problem",
    "format_plan",
    "install_hint",
    "iter_episodes",
    "lazy_exports",
    "parse_for_monitor",
    "parse_plan",
    "reverse_motion",
]

_HOMES: Final = {
    "BIN_CENTERS": "progress_monitor._actions",
    "COORD_MAX": "progress_monitor._plan",
    "DEPTH_MAX": "progress_monitor._plan",
    "DETECTORS": "progress_monitor.detectors",
    "GRIPPER_INDEX": "progress_monitor._recovery",
    "GRIPPER_OPEN": "progress_monitor._recovery",
    "MAX_COUNT": "progress_monitor._plan",
    "MAX_DESCRIPTION_LENGTH": "progress_monitor._plan",
    "MAX_TEXT_LENGTH": "progress_monitor._parser",
    "MAX_OPENING": "progress_monitor._plan",
    "MAX_TRAJECTORY_POINTS": "progress_monitor._plan",
    "MIN_OPENING": "progress_monitor._plan",
    "N_BINS": "progress_monitor._actions",
    "PLAN_FIELDS": "progress_monitor._plan",
    "PRESETS": "progress_monitor._config",
    "REWIND_INSTRUCTION": "progress_monitor._rewind",
    "ActionDecoder": "progress_monitor._actions",
    "AllOf": "progress_monitor.detectors",
    "Anomaly": "progress_monitor.detectors",
    "AnyOf": "progress_monitor.detectors",
    "CalibrationGrid": "progress_monitor.offline",
    "ChunkBroker": "progress_monitor._broker",
    "ConfigError": "progress_monitor._errors",
    "CountConfidence": "progress_monitor.detectors",
    "CountConfidenceConfig": "progress_monitor.detectors",
    "EmptyGrasp": "progress_monitor.detectors",
    "EmptyGraspConfig": "progress_monitor.detectors",
    "CountRegression": "progress_monitor.detectors",
    "CountRegressionConfig": "progress_monitor._config",
    "DebouncedCountRegression": "progress_monitor.detectors",
    "DebouncedCountRegressionConfig": "progress_monitor.detectors",
    "Decision": "progress_monitor._monitor",
    "Detector": "progress_monitor.detectors",
    "DetectorCheckError": "progress_monitor.detectors",
    "DetectorConfig": "progress_monitor.detectors",
    "GripperReplay": "progress_monitor._recovery",
    "LogFormatError": "progress_monitor.offline",
    "MonitorConfig": "progress_monitor._config",
    "MonitoredLeRobotPolicy": "progress_monitor.adapters",
    "MonitoredPolicy": "progress_monitor.adapters",
    "Plan": "progress_monitor._plan",
    "PlanError": "progress_monitor._errors",
    "PlanParseError": "progress_monitor._errors",
    "Point": "progress_monitor._plan",
    "ProgressMonitor": "progress_monitor._monitor",
    "ProgressMonitorError": "progress_monitor._errors",
    "ProgressStall": "progress_monitor.detectors",
    "ProgressStallConfig": "progress_monitor.detectors",
    "QueryInfo": "progress_monitor._broker",
    "Reading": "progress_monitor._recorder",
    "ReverseReplay": "progress_monitor._recovery",
    "RewindConfig": "progress_monitor._config",
    "ReturnHome": "progress_monitor._rewind",
    "RewindScheduler": "progress_monitor._rewind",
    "RolloutLogWriter": "progress_monitor.offline",
    "StateError": "progress_monitor._errors",
    "StateRecorder": "progress_monitor._recorder",
    "Subtask": "progress_monitor._plan",
    "TrajectoryStagnation": "progress_monitor.detectors",
    "TrajectoryStagnationConfig": "progress_monitor._config",
    "build_detector": "progress_monitor._monitor",
    "calibrate": "progress_monitor.offline._calibrate",
    "check_detector": "progress_monitor.detectors",
    "description_problem": "progress_monitor._plan",
    "format_plan": "progress_monitor._formatter",
    "install_hint": "progress_monitor._extras",
    "iter_episodes": "progress_monitor.offline",
    "parse_for_monitor": "progress_monitor._parser",
    "parse_plan": "progress_monitor._parser",
    "reverse_motion": "progress_monitor._recovery",
}
"""The private module that defines each exported name."""

_OLD_MODULES: Final = frozenset(
    {"actions", "adapters", "atomic", "broker", "config", "detectors", "errors", "formatter", "monitor",
     "offline", "parser", "plan", "presets", "recorder", "recovery", "rewind", "testing"}
)  # fmt: skip
"""Submodules that resolve as attributes (``progress_monitor.offline``); the deprecated ones warn on use."""

_, __getattr__, __dir__ = lazy_exports(__name__, _HOMES, globals(), submodules=_OLD_MODULES)
