"""Offline tools: rollout logs, replay of detector configurations, metrics and calibration.

Everything here is pure Python and streams: episodes are read, replayed and counted one at a time.
Plots (:func:`~progress_monitor.offline.plot_timeline`) need the ``plot`` extra
(``pip install -e ".[plot]"`` from a clone).
"""

from progress_monitor.offline._benchmark import DetectionBenchmark, DetectionRow, run_benchmark
from progress_monitor.offline._benchmark_plot import plot_benchmark
from progress_monitor.offline._calibrate import (
    CalibrationGrid,
    CalibrationResult,
    ChainPick,
    DetectorCalibration,
    allowed_false_alarms,
    build_chains,
    calibrate,
    has_rewinds,
    split_of,
)
from progress_monitor.offline._logs import detect_format, expand_sources, iter_episodes, recorded_rewinds
from progress_monitor.offline._metrics import DetectionMetrics, MetricsAccumulator, markdown_table
from progress_monitor.offline._plots import plot_timeline
from progress_monitor.offline._progress import Progress
from progress_monitor.offline._replay import EpisodeReplay, Firing, read_plan, replay, replay_episode
from progress_monitor.offline._report import ReplayReport, firing_lines
from progress_monitor.offline._schema import (
    ROLLOUT_FORMAT,
    ROLLOUT_VERSION,
    SPR_FRAME_FIELDS,
    Episode,
    LogFormat,
    LogFormatError,
    PartialRecordError,
    QueryRecord,
    spr_frame_plan,
    spr_frame_reading,
)
from progress_monitor.offline._synthetic import synthetic_episode, synthetic_episodes, write_synthetic_log
from progress_monitor.offline._writer import RolloutLogWriter

__all__ = [
    "ROLLOUT_FORMAT",
    "ROLLOUT_VERSION",
    "SPR_FRAME_FIELDS",
    "CalibrationGrid",
    "CalibrationResult",
    "ChainPick",
    "DetectionBenchmark",
    "DetectionMetrics",
    "DetectionRow",
    "DetectorCalibration",
    "Episode",
    "EpisodeReplay",
    "Firing",
    "LogFormat",
    "LogFormatError",
    "MetricsAccumulator",
    "PartialRecordError",
    "Progress",
    "QueryRecord",
    "ReplayReport",
    "RolloutLogWriter",
    "allowed_false_alarms",
    "build_chains",
    "calibrate",
    "detect_format",
    "expand_sources",
    "firing_lines",
    "has_rewinds",
    "iter_episodes",
    "markdown_table",
    "plot_benchmark",
    "plot_timeline",
    "read_plan",
    "recorded_rewinds",
    "replay",
    "replay_episode",
    "run_benchmark",
    "split_of",
    "spr_frame_plan",
    "spr_frame_reading",
    "synthetic_episode",
    "synthetic_episodes",
    "write_synthetic_log",
]
