"""The streaming reader of our rollout logs (see :mod:`progress_monitor.offline._logs`); the SPR
reader is in :mod:`progress_monitor.offline._spr_reader`."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from progress_monitor._errors import PlanError
from progress_monitor._plan import Plan
from progress_monitor.offline._schema import (
    ROLLOUT_FORMAT,
    ROLLOUT_VERSION,
    Episode,
    LogFormatError,
    QueryRecord,
)

__all__ = ["read_rollout"]

Fail = Callable[[LogFormatError], None]


def _json_line(raw: bytes) -> Any:
    """One line's JSON value; raises ``ValueError`` naming what is wrong with it."""
    try:
        line = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"not valid UTF-8 at byte {err.start}") from None
    try:
        return json.loads(line)
    except json.JSONDecodeError as err:
        raise ValueError(f"not valid JSON at column {err.colno}: {err.msg}") from None
    except RecursionError:
        raise ValueError("not readable JSON: nested too deeply") from None
    except ValueError as err:  # an integer of more than sys.get_int_max_str_digits() digits
        raise ValueError(f"not readable JSON: {err}") from None


def _json_lines(path: Path, fail: Fail) -> Iterator[tuple[int, dict[str, Any]]]:
    # Bytes, decoded line by line: one bad line (bad UTF-8, too deep, too many digits) is skipped
    # and reported, the rest of the file is read.
    with open(path, "rb") as file:
        for lineno, raw in enumerate(file, 1):
            if not raw.strip():
                continue
            try:
                record = _json_line(raw.rstrip(b"\r\n"))
            except ValueError as err:
                fail(LogFormatError(path, lineno, str(err)))
                continue
            if not isinstance(record, dict):
                fail(
                    LogFormatError(
                        path, lineno, f"a record must be a JSON object, actual value: {record!r:.60}"
                    )
                )
                continue
            yield lineno, record


def _missing(record: Mapping[str, Any], names: tuple[str, ...]) -> str | None:
    missing = [name for name in names if name not in record]
    if not missing:
        return None
    return "missing field" + ("s" if len(missing) > 1 else "") + ": " + ", ".join(repr(m) for m in missing)


def _optional(record: Mapping[str, Any], name: str, kind: type | tuple[type, ...]) -> Any:
    value = record.get(name)
    if value is not None and (not isinstance(value, kind) or (isinstance(value, bool) and kind is int)):
        raise ValueError(
            f"field {name!r} must be {getattr(kind, '__name__', kind)} or null, actual value: {value!r:.60}"
        )
    return value


def _query(path: Path, lineno: int, record: Mapping[str, Any], rewinding: bool, fail: Fail) -> QueryRecord:
    query = record["query"]
    if isinstance(query, bool) or not isinstance(query, int) or query < 0:
        raise ValueError(f"field 'query' must be an integer >= 0, actual value: {query!r}")
    env_step = _optional(record, "env_step", int)
    instruction = _optional(record, "instruction", str)
    answer = _optional(record, "answer", str)
    decision = _optional(record, "decision", dict)
    plan = None
    raw_plan = record.get("plan")
    if raw_plan is not None:
        try:
            plan = Plan.from_dict(raw_plan)
        except PlanError as err:
            # The query stays (the monitor keeps running on it as a query without a reading).
            fail(LogFormatError(path, lineno, f"field 'plan' is not a valid plan: {err}"))
    return QueryRecord(query, env_step, instruction, answer, plan, decision, rewinding, lineno)


def read_rollout(path: Path, fail: Fail) -> Iterator[Episode]:
    """Episodes of one of our JSONL rollout logs, one at a time."""
    source = str(path)
    current: str | None = None
    task: str | None = None
    queries: list[QueryRecord] = []
    previous_rewinding = False

    def unfinished() -> Episode:
        return Episode(current or "", source, "rollout", task, None, None, tuple(queries))

    for lineno, record in _json_lines(path, fail):
        kind = record.get("type")
        if kind == "header":
            if record.get("format") != ROLLOUT_FORMAT or record.get("version") != ROLLOUT_VERSION:
                # Another schema: its records are not read as if they were ours.
                fail(
                    LogFormatError(
                        path,
                        lineno,
                        f"unsupported header (expected format {ROLLOUT_FORMAT!r} "
                        f"version {ROLLOUT_VERSION}; the rest of the file is not read): {record!r:.80}",
                    )
                )
                break
            continue
        if kind not in ("query", "episode"):
            fail(
                LogFormatError(
                    path,
                    lineno,
                    f"field 'type' must be 'header', 'query' or 'episode', actual value: {kind!r}",
                )
            )
            continue
        problem = _missing(record, ("episode",) if kind == "episode" else ("episode", "query"))
        if problem is None and not isinstance(record["episode"], str):
            problem = f"field 'episode' must be a string, actual value: {record['episode']!r}"
        if problem is not None:
            fail(LogFormatError(path, lineno, f"{kind} record: {problem}"))
            continue
        episode_id: str = record["episode"]
        if current is not None and episode_id != current:
            fail(LogFormatError(path, lineno, f"episode {current!r} has no episode record"))
            yield unfinished()
            current, queries = None, []
        if kind == "query":
            if current is None:
                current, task, previous_rewinding = episode_id, _text(record.get("task")), False
            instruction = record.get("instruction")
            rewinding = (
                instruction != task
                if isinstance(instruction, str) and task is not None
                else previous_rewinding
            )
            try:
                query = _query(path, lineno, record, rewinding, fail)
            except ValueError as err:
                fail(LogFormatError(path, lineno, f"query record: {err}"))
                continue
            if queries and query.query <= queries[-1].query:
                fail(
                    LogFormatError(
                        path, lineno, f"query {query.query} does not follow query {queries[-1].query}"
                    )
                )
                continue
            queries.append(query)
            previous_rewinding = bool(query.decision.get("rewinding")) if query.decision else False
            continue
        success = record.get("success")
        length = record.get("length")
        extra = record.get("extra")
        yield Episode(
            episode_id,
            source,
            "rollout",
            task if current is not None else _text(record.get("task")),
            None if success is None else bool(success),
            length if isinstance(length, int) and not isinstance(length, bool) else None,
            tuple(queries),
            extra if isinstance(extra, dict) else {},
        )
        current, task, queries = None, None, []
    if current is not None:
        fail(LogFormatError(path, 0, f"the file ends inside episode {current!r} (no episode record)"))
        yield unfinished()


def _text(value: Any) -> str | None:
    return value if isinstance(value, str) else None
