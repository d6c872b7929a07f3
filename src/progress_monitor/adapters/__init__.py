"""Adapters that put the monitor inside other people's policy loops.

- :class:`MonitoredPolicy`: openpi-style policies (``infer(obs) -> dict``) and plain callables.
- :class:`MonitoredLeRobotPolicy`: LeRobot-style policies (``select_action``,
  ``predict_action_chunk``, ``reset``), without importing lerobot.
- ``ProgressMonitorWrapper`` / ``ProgressMonitorVectorWrapper``: gymnasium wrappers (one env, a
  vector env) reporting the decision in ``info``; loaded lazily, they need the ``gym`` extra
  (``pip install -e ".[gym]"`` from a clone).

All of them broker chunks with :class:`~progress_monitor.ChunkBroker` and call ``on_query``
with a :class:`~progress_monitor.QueryInfo` (episode id, query index, env step...).
"""

from __future__ import annotations

from progress_monitor._lazy import lazy_exports
from progress_monitor.adapters._lerobot import MonitoredLeRobotPolicy
from progress_monitor.adapters._monitored_policy import AnswerReader, MonitoredPolicy, read_answer

__all__ = [
    "AnswerReader",
    "MonitoredLeRobotPolicy",
    "MonitoredPolicy",
    "ProgressMonitorVectorWrapper",
    "ProgressMonitorWrapper",
    "read_answer",
]


_, __getattr__, __dir__ = lazy_exports(
    __name__,
    {"ProgressMonitorWrapper": "._gym_wrapper", "ProgressMonitorVectorWrapper": "._gym_vector"},
    globals(),
)
