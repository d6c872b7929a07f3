"""Detectors: small composable strategies that watch a policy's plans for lost progress."""

from progress_monitor.detectors.base import MISSING_POLICIES, Anomaly, Detector, MissingPolicy
from progress_monitor.detectors.checker import DetectorCheckError, check_detector, probe_sequences
from progress_monitor.detectors.combinators import AllOf, AnyOf
from progress_monitor.detectors.count_regression import CountRegression
from progress_monitor.detectors.stagnation import TrajectoryStagnation, trajectory_spread
from progress_monitor.detectors.window import WindowDetector

__all__ = [
    "MISSING_POLICIES",
    "AllOf",
    "Anomaly",
    "AnyOf",
    "CountRegression",
    "Detector",
    "DetectorCheckError",
    "MissingPolicy",
    "TrajectoryStagnation",
    "WindowDetector",
    "check_detector",
    "probe_sequences",
    "trajectory_spread",
]
