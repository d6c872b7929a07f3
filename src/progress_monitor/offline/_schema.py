"""The rollout log schema: the records an episode is read into, the formats, the format error.

Its own module so that the readers (:mod:`progress_monitor.offline._readers`, ``_spr_reader``)
and the entry point that dispatches to them (:mod:`progress_monitor.offline._logs`) import it, and
not each other: the schema imports nothing of the offline package. The SPR frame readings
(:func:`spr_frame_reading`, :func:`spr_frame_plan`) are the public SPR log's schema, read field by field.

The full schema of our format is in ``docs/integration.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Literal

from progress_monitor._errors import PlanError, ProgressMonitorError
from progress_monitor._plan import Plan, Subtask, description_problem

__all__ = [
    "ROLLOUT_FORMAT",
    "ROLLOUT_VERSION",
    "SPR_FRAME_FIELDS",
    "Episode",
    "LogFormat",
    "LogFormatError",
    "PartialRecordError",
    "QueryRecord",
    "spr_frame_plan",
    "spr_frame_reading",
]

ROLLOUT_FORMAT: Final = "progress-monitor/rollout"
"""The ``format`` field of our log's header line."""
ROLLOUT_VERSION: Final = 1
"""The schema version written in the header; readers accept this version only."""
SPR_FRAME_FIELDS: Final = (
    "timestep",
    "subtask_count",
    "trajectory",
    "subtask_points",
    "reset_mode",
    "reset_counter",
    "action",
    "done",
)
"""The fields of a public SPR per-frame log record."""
_SPR_REQUIRED: Final = ("timestep", "subtask_count", "trajectory")
_RECORD_TYPES: Final = frozenset({"header", "query", "episode"})

LogFormat = Literal["rollout", "spr"]
ErrorHandler = Callable[["LogFormatError"], None]


class LogFormatError(ProgressMonitorError, ValueError):
    """A log record could not be read; the message names the file and the line.

    Attributes:
        path: the file.
        line: 1-based line number (0 when the problem concerns the whole file).
        detail: what was wrong.

    Example:
        >>> str(LogFormatError("runs/a.jsonl", 12, "not valid JSON at column 5: Expecting ','"))
        "runs/a.jsonl:12: not valid JSON at column 5: Expecting ','"
    """

    def __init__(self, path: str | Path, line: int, detail: str) -> None:
        self.path = str(path)
        self.line = line
        self.detail = detail
        where = f"{self.path}:{line}" if line else self.path
        super().__init__(f"{where}: {detail}")

    def __reduce__(self) -> tuple[object, ...]:
        return (type(self), (self.path, self.line, self.detail))


class PartialRecordError(LogFormatError):
    """A record was read in part: some of its fields were kept (the message says which)."""


@dataclass(frozen=True, slots=True)
class QueryRecord:
    """One model query of a recorded episode.

    Attributes:
        query: 0-based query index within the episode.
        env_step: environment step at which the model was queried, if known.
        instruction: the instruction the model was given, if recorded.
        answer: the model's answer text, or ``None``.
        plan: the parsed plan (used when there is no answer text), or ``None``.
        decision: the recording monitor's decision event (:meth:`Decision.to_event`), or ``None``.
        rewinding: the answer was given under a rewind instruction in the recorded run.
        line: where the record is in its file (1-based; 0 for array-based files).
    """

    query: int
    env_step: int | None
    instruction: str | None
    answer: str | None
    plan: Plan | None
    decision: Mapping[str, Any] | None
    rewinding: bool
    line: int = 0


@dataclass(frozen=True, slots=True)
class Episode:
    """One recorded episode: its queries and its outcome.

    Attributes:
        episode_id: the id (ours: as written; spr: the file's path without its suffix).
        source: the file it came from.
        format: ``"rollout"`` or ``"spr"``.
        task: the task instruction, if known.
        success: whether the episode succeeded; ``None`` when unlabelled.
        length: episode length in environment steps, if known.
        queries: the model queries, in order.
        extra: other fields of the episode record.
    """

    episode_id: str
    source: str
    format: LogFormat
    task: str | None
    success: bool | None
    length: int | None
    queries: tuple[QueryRecord, ...]
    extra: Mapping[str, Any] = field(default_factory=dict)


def _integral(value: Any) -> Any:
    # JSON writers turn integers into floats (the public SPR code logs positions as [82.0, 146.0]):
    # integral floats become ints, other floats are rounded; the rest is left for Plan to reject.
    if isinstance(value, float) and math.isfinite(value):
        return int(value) if value.is_integer() else round(value)
    return value


def _points(value: Any, name: str) -> tuple[tuple[Any, ...], ...]:
    if not isinstance(value, list):
        raise PlanError(f"{name} must be a list of [x, y] pairs, actual value: {value!r:.80}")
    out = []
    for p in value:
        if not isinstance(p, list):
            raise PlanError(f"{name} must be a list of [x, y] pairs, actual value: {value!r:.80}")
        out.append(tuple(_integral(v) for v in p))
    return tuple(out)


def _subtasks(value: Any) -> tuple[Subtask, ...]:
    """``subtask_points`` as the public code writes it (``{"index", "position", "description"}``
    dicts, from ``annotate_frame``) or as bare ``[x, y]`` pairs."""
    if isinstance(value, list) and value and all(isinstance(p, Mapping) for p in value):
        points = _points([p.get("position") for p in value], "subtask_points[].position")
        descriptions = [p.get("description") for p in value]
        texts = [" ".join(d.split()) if isinstance(d, str) else None for d in descriptions]
        if any(t is None or description_problem(t) is not None for t in texts):
            texts = [None] * len(texts)  # descriptions are never read by a detector: keep the points
        return tuple(Subtask(t, pt) for t, pt in zip(texts, points, strict=True))  # type: ignore[arg-type]
    return tuple(Subtask(None, pt) for pt in _points(value, "subtask_points"))  # type: ignore[arg-type]


def spr_frame_reading(frame: Mapping[str, Any]) -> Plan:
    """The plan an SPR frame records, each field read on its own: a field that cannot be read is
    ``None`` and its problem is in :attr:`Plan.problems` (as the public loop, which keeps the count
    whatever the other fields hold).

    Example:
        >>> frame = {"subtask_count": 1, "trajectory": [[300, 5]],
        ...          "subtask_points": [{"index": 1, "position": [10.0, 20.0], "description": "pick"}]}
        >>> plan = spr_frame_reading(frame)
        >>> plan.count, plan.subtasks[0], plan.trajectory, plan.problems
        (1, Subtask(description='pick', point=Point(x=10, y=20)), None, \
('trajectory: trajectory[0].x must be in [0, 255], actual value: 300',))
    """
    fields: dict[str, Any] = {}
    problems: list[str] = []
    readers: tuple[tuple[str, str, Callable[[Any], Any]], ...] = (
        ("count", "subtask_count", _integral),
        ("subtasks", "subtask_points", _subtasks),
        ("trajectory", "trajectory", lambda v: _points(v, "trajectory")),
    )
    for name, key, read in readers:
        value = frame.get(key)
        if value is None:
            continue
        try:
            fields[name] = getattr(Plan(**{name: read(value)}), name)
        except (PlanError, TypeError) as err:
            problems.append(f"{key}: {err}")
    return Plan(**fields, problems=tuple(problems))


def spr_frame_plan(frame: Mapping[str, Any]) -> Plan:
    """The plan an SPR frame records: count, subtasks (points, descriptions where the log has
    them) and trajectory.

    Raises:
        PlanError: a value is out of range or malformed (see :func:`spr_frame_reading` to keep
            the fields that can be read).

    Example:
        >>> frame = {"subtask_count": 1, "subtask_points": [[10, 20]], "trajectory": [[5.0, 5]]}
        >>> plan = spr_frame_plan(frame)
        >>> plan.count, plan.next_point, plan.trajectory
        (1, Point(x=10, y=20), (Point(x=5, y=5),))
    """
    plan = spr_frame_reading(frame)
    if plan.problems:
        raise PlanError(plan.problems[0])
    return plan
