"""Rollout logs: our per-query JSONL schema, its atomic writer, and streaming readers.

Two formats are read, detected by content (never by file name):

- **rollout** (ours, written by :class:`~progress_monitor.offline.RolloutLogWriter`): JSON
  Lines, one record per line. A ``header`` line, then per episode its ``query`` records followed
  by one ``episode`` record.
  The full schema is in ``docs/integration.md``.
- **spr** (the public SPR evaluation): one file per episode holding per-frame dicts with
  ``timestep``, ``subtask_count``, ``trajectory``, ``subtask_points``, ``reset_mode``,
  ``reset_counter``, ``action`` and ``done``, as a JSON array, an object with a ``frames`` list,
  or JSON Lines.

Readers yield one :class:`Episode` at a time, so memory stays bounded by the longest episode.
"""

from __future__ import annotations

import glob
import json
import math
from collections.abc import Callable, Iterable, Iterator, Mapping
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
    "detect_format",
    "expand_sources",
    "iter_episodes",
    "recorded_rewinds",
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
_LOG_SUFFIXES: Final = (".jsonl", ".json")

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


def expand_sources(sources: Iterable[str | Path]) -> Iterator[Path]:
    """Files named by ``sources``: files as given, directories searched recursively for ``*.jsonl``
    and ``*.json``, anything else as a glob pattern; sorted within each source, no duplicates.

    Raises:
        FileNotFoundError: a source names nothing.
    """
    seen: set[Path] = set()
    for source in sources:
        path = Path(source)
        if path.is_file():
            found = [path]
        elif path.is_dir():
            # rglob raises OSError (PermissionError) on a folder it cannot list: left to the caller
            found = sorted(p for p in path.rglob("*") if p.suffix in _LOG_SUFFIXES and p.is_file())
        else:
            found = sorted(Path(p) for p in glob.glob(str(source), recursive=True) if Path(p).is_file())
            if not found:
                raise FileNotFoundError(f"no log file matches {str(source)!r}")
        for p in found:
            if p not in seen:
                seen.add(p)
                yield p


def detect_format(path: str | Path) -> LogFormat:
    """Which log format ``path`` holds, read from its first line.

    Raises:
        LogFormatError: the file is empty or holds neither format.
    """
    with open(path, "rb") as file:
        raw = b""
        for line in file:
            if line.strip():
                raw = line.strip()
                break
    if not raw:
        raise LogFormatError(path, 0, "the file is empty")
    first = raw.decode("utf-8", errors="replace")  # a bad byte is reported by the reader, per line
    if first.startswith("["):
        return "spr"
    if not first.startswith("{"):
        raise LogFormatError(path, 1, "not a log: the first line is neither a JSON object nor an array")
    try:
        record = json.loads(first)
    except (ValueError, RecursionError):
        return "spr"  # a pretty-printed JSON object: the spr {"frames": [...]} layout
    if isinstance(record, dict) and record.get("type") in _RECORD_TYPES:
        return "rollout"
    if isinstance(record, dict) and ("timestep" in record or "frames" in record):
        return "spr"
    raise LogFormatError(
        path, 1, "neither a rollout log record (with 'type') nor an SPR frame (with 'timestep')"
    )


def iter_episodes(
    sources: Iterable[str | Path],
    *,
    on_error: ErrorHandler | None = None,
    labels: Mapping[str, bool] | None = None,
    query_every: int | None = None,
) -> Iterator[Episode]:
    """Stream the episodes of every log in ``sources`` (see :func:`expand_sources`), one at a time.

    Args:
        sources: files, directories or glob patterns, in either format.
        on_error: called with each :class:`LogFormatError`; the bad record (or file) is skipped and
            reading goes on. ``None`` raises the first error instead.
        labels: episode id -> success, overriding what the logs say.
        query_every: for spr logs, the frames logged per model query (the public code logs one
            per executed action, repeating the query's prediction); ``None`` infers it per log
            (see :mod:`progress_monitor.offline._spr_reader`) and records what was used in
            ``Episode.extra["frames_per_query"]`` and ``["frames_per_query_source"]``.

    Raises:
        LogFormatError: a bad record, when ``on_error`` is ``None``.
        FileNotFoundError: a source names nothing.
    """
    if query_every is not None and (
        isinstance(query_every, bool) or not isinstance(query_every, int) or query_every < 1
    ):
        raise ValueError(f"query_every must be an integer >= 1 or None, actual value: {query_every!r}")
    from progress_monitor.offline import _readers, _spr_reader

    spr_state = _spr_reader.SprReadState()

    def fail(err: LogFormatError) -> None:
        if on_error is None:
            raise err
        on_error(err)

    for path in expand_sources(sources):
        try:
            kind = detect_format(path)
        except LogFormatError as err:
            fail(err)
            continue
        except (OSError, UnicodeDecodeError) as err:
            fail(LogFormatError(path, 0, f"cannot read the file: {err}"))
            continue
        if kind == "rollout":
            episodes = _readers.read_rollout(path, fail)
        else:
            episodes = _spr_reader.read_spr(path, fail, query_every, spr_state)
        try:
            for episode in episodes:
                label = None if labels is None else _label(labels, episode)
                if label is not None:
                    episode = Episode(
                        episode.episode_id,
                        episode.source,
                        episode.format,
                        episode.task,
                        label,
                        episode.length,
                        episode.queries,
                        episode.extra,
                    )
                yield episode
        except (OSError, UnicodeDecodeError) as err:
            # The rest of this file is unreadable; the episodes read before it were yielded.
            fail(LogFormatError(path, 0, f"cannot read the rest of the file: {err}"))


def recorded_rewinds(episode: Episode) -> tuple[int, ...]:
    """The positions of the queries at which the recorded run started a rewind.

    A query whose recorded decision says ``rewind_started`` (this covers reverse replay, which
    changes no instruction), or, without decisions, the query just before a run of queries
    answered under the rewind instruction (``QueryRecord.rewinding``).

    Example:
        >>> qs = tuple(QueryRecord(i, None, None, None, None, None, r) for i, r in enumerate([0, 0, 1, 1, 0]))
        >>> recorded_rewinds(Episode("e", "-", "spr", None, True, None, qs))
        (1,)
    """
    queries = episode.queries
    starts = []
    for i, record in enumerate(queries):
        started = bool(record.decision.get("rewind_started")) if record.decision else False
        following = i + 1 < len(queries) and queries[i + 1].rewinding and not record.rewinding
        if started or (following and not (queries[i + 1].decision or record.decision)):
            starts.append(i)
    return tuple(starts)


def _label(labels: Mapping[str, bool], episode: Episode) -> bool | None:
    # An id, then the file path, then (spr, one episode a file) the file name without its suffix.
    keys = [episode.episode_id, episode.source]
    if episode.format == "spr":
        keys.append(Path(episode.source).stem)
    for key in keys:
        if key in labels:
            return bool(labels[key])
    return None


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
