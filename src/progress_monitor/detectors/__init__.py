"""Detectors: small composable strategies that watch a policy's plans for lost progress."""

from progress_monitor.detectors._approach import ApproachStall, ApproachStallConfig, goal_distance
from progress_monitor.detectors._base import MISSING_POLICIES, Anomaly, Detector, MissingPolicy
from progress_monitor.detectors._checker import DetectorCheckError, check_detector, probe_sequences
from progress_monitor.detectors._combinators import AllOf, AnyOf
from progress_monitor.detectors._confidence import CountConfidence, CountConfidenceConfig
from progress_monitor.detectors._count_regression import CountRegression, CountRegressionConfig
from progress_monitor.detectors._debounced import DebouncedCountRegression, DebouncedCountRegressionConfig
from progress_monitor.detectors._empty_grasp import EmptyGrasp, EmptyGraspConfig
from progress_monitor.detectors._registry import (
    DETECTORS,
    UnknownDetectorError,
    detector_type,
    register_detector,
)
from progress_monitor.detectors._spec import Axis, DetectorConfig
from progress_monitor.detectors._stagnation import (
    TrajectoryStagnation,
    TrajectoryStagnationConfig,
    trajectory_spread,
)
from progress_monitor.detectors._stall import ProgressStall, ProgressStallConfig, StallRecorder
from progress_monitor.detectors._time_budget import TimeBudget, TimeBudgetConfig
from progress_monitor.detectors._window import WindowDetector

__all__ = [
    "DETECTORS",
    "MISSING_POLICIES",
    "AllOf",
    "Anomaly",
    "AnyOf",
    "ApproachStall",
    "ApproachStallConfig",
    "Axis",
    "CountConfidence",
    "CountConfidenceConfig",
    "CountRegression",
    "CountRegressionConfig",
    "DebouncedCountRegression",
    "DebouncedCountRegressionConfig",
    "Detector",
    "DetectorCheckError",
    "DetectorConfig",
    "EmptyGrasp",
    "EmptyGraspConfig",
    "MissingPolicy",
    "ProgressStall",
    "ProgressStallConfig",
    "StallRecorder",
    "TimeBudget",
    "TimeBudgetConfig",
    "TrajectoryStagnation",
    "TrajectoryStagnationConfig",
    "UnknownDetectorError",
    "WindowDetector",
    "check_detector",
    "detector_type",
    "goal_distance",
    "probe_sequences",
    "register_detector",
    "trajectory_spread",
]
