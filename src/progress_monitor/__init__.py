"""progress_monitor: progress awareness and rewind recovery for vision-language-action policies.

Read the plan a policy writes at each query (remaining subtasks with goal points, a planned gripper
trajectory), detect when progress regresses or stalls, and recover by rewinding::

    from progress_monitor import ProgressMonitor

    monitor = ProgressMonitor.from_preset("paper")
    monitor.reset("put the bowl on the plate")
    decision = monitor.step(model_answer_text)
    next_instruction = decision.instruction

The core is pure Python (pydantic for configs); it never imports torch, a simulator or a tokenizer.
"""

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
from progress_monitor.offline import (
    CalibrationGrid,
    LogFormatError,
    RolloutLogWriter,
    calibrate,
    iter_episodes,
)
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
