"""Offline tools: rollout logs, replay of detector configurations, metrics and calibration.

Everything here is pure Python and streams: episodes are read, replayed and counted one at a time.
Plots (:func:`~progress_monitor.offline.plots.plot_timeline`) need the ``plot`` extra
(``pip install -e ".[plot]"`` from a clone).
"""

from progress_monitor.offline.calibrate import (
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
from progress_monitor.offline.logs import (
    ROLLOUT_FORMAT,
    ROLLOUT_VERSION,
    SPR_FRAME_FIELDS,
    Episode,
    LogFormat,
    LogFormatError,
    PartialRecordError,
    QueryRecord,
    detect_format,
    expand_sources,
    iter_episodes,
    spr_frame_plan,
    spr_frame_reading,
)
from progress_monitor.offline.metrics import DetectionMetrics, MetricsAccumulator, markdown_table
from progress_monitor.offline.progress import Progress
from progress_monitor.offline.replay import EpisodeReplay, Firing, read_plan, replay, replay_episode
from progress_monitor.offline.writer import RolloutLogWriter

__all__ = [
    "ROLLOUT_FORMAT",
    "ROLLOUT_VERSION",
    "SPR_FRAME_FIELDS",
    "CalibrationGrid",
    "CalibrationResult",
    "ChainPick",
    "DetectionMetrics",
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
    "RolloutLogWriter",
    "allowed_false_alarms",
    "build_chains",
    "calibrate",
    "detect_format",
    "expand_sources",
    "has_rewinds",
    "iter_episodes",
    "markdown_table",
    "read_plan",
    "replay",
    "replay_episode",
    "split_of",
    "spr_frame_plan",
    "spr_frame_reading",
]
