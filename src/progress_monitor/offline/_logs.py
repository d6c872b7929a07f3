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

import glob
import json
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Final

from progress_monitor.offline import _readers, _spr_reader
from progress_monitor.offline._schema import (
    _RECORD_TYPES,
    ROLLOUT_FORMAT,
    ROLLOUT_VERSION,
    SPR_FRAME_FIELDS,
    Episode,
    ErrorHandler,
    LogFormat,
    LogFormatError,
    PartialRecordError,
    QueryRecord,
    spr_frame_plan,
    spr_frame_reading,
)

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

_LOG_SUFFIXES: Final = (".jsonl", ".json")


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
