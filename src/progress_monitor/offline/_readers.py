"""Streaming readers of the two log formats (see :mod:`progress_monitor.offline.logs`)."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from progress_monitor.errors import PlanError
from progress_monitor.offline.logs import (
    _SPR_REQUIRED,
    ROLLOUT_FORMAT,
    ROLLOUT_VERSION,
    Episode,
    LogFormatError,
    QueryRecord,
    spr_frame_plan,
)
from progress_monitor.plan import Plan

__all__ = ["read_rollout", "read_spr"]

Fail = Callable[[LogFormatError], None]


def _json_lines(path: Path, fail: Fail) -> Iterator[tuple[int, dict[str, Any]]]:
    with open(path, encoding="utf-8") as file:
        for lineno, line in enumerate(file, 1):
            if not line.strip():
                continue
            try:
                record = json.loads(line.rstrip("\r\n"))
            except json.JSONDecodeError as err:
                fail(LogFormatError(path, lineno, f"not valid JSON at column {err.colno}: {err.msg}"))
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
                fail(
                    LogFormatError(
                        path,
                        lineno,
                        f"unsupported header (expected format {ROLLOUT_FORMAT!r} "
                        f"version {ROLLOUT_VERSION}): {record!r:.80}",
                    )
                )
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


def _spr_frames(path: Path, fail: Fail) -> tuple[Mapping[str, Any], Iterator[tuple[int, Any]]]:
    with open(path, encoding="utf-8") as file:
        head = file.read(1)
        while head and head.isspace():
            head = file.read(1)
    if head == "{":
        with open(path, encoding="utf-8") as file:
            first = file.readline()
        try:
            json.loads(first)
        except json.JSONDecodeError:
            pass  # a pretty-printed object: read as a whole below
        else:
            try:
                whole = json.loads(Path(path).read_text(encoding="utf-8"))
            except json.JSONDecodeError:
                return {}, iter(_json_lines(path, fail))  # JSON Lines of frames
            if isinstance(whole, dict) and "frames" not in whole:
                return {}, iter([(1, whole)])
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        fail(LogFormatError(path, err.lineno, f"not valid JSON at column {err.colno}: {err.msg}"))
        return {}, iter(())
    if isinstance(data, dict):
        frames = data.get("frames")
        if not isinstance(frames, list):
            fail(LogFormatError(path, 0, "an SPR log object must hold a 'frames' list"))
            return {}, iter(())
        meta = {k: v for k, v in data.items() if k != "frames"}
        return meta, iter((0, f) for f in frames)
    if not isinstance(data, list):
        fail(
            LogFormatError(
                path, 0, f"an SPR log must be a list of frames, actual type: {type(data).__name__}"
            )
        )
        return {}, iter(())
    return {}, iter((0, f) for f in data)


def read_spr(path: Path, fail: Fail, query_every: int) -> Iterator[Episode]:
    """The episode of one public SPR per-frame log (one file, one episode)."""
    meta, frames = _spr_frames(path, fail)
    queries: list[QueryRecord] = []
    predictions = 0
    seen_done = False
    any_done_field = False
    last_step = -1
    frame_count = 0
    task = _text(meta.get("task")) or _text(meta.get("instruction"))
    for index, (lineno, frame) in enumerate(frames):
        where = f"frame {index}"
        if not isinstance(frame, dict):
            fail(LogFormatError(path, lineno, f"{where} must be a JSON object, actual value: {frame!r:.60}"))
            continue
        problem = _missing(frame, _SPR_REQUIRED)
        if problem is not None:
            fail(LogFormatError(path, lineno, f"{where}: {problem}"))
            continue
        frame_count += 1
        timestep = frame["timestep"]
        if isinstance(timestep, int) and not isinstance(timestep, bool):
            last_step = max(last_step, timestep)
        if "done" in frame:
            any_done_field = True
            seen_done = seen_done or bool(frame["done"])
        task = task or _text(frame.get("task")) or _text(frame.get("instruction"))
        if frame["subtask_count"] is None and frame["trajectory"] is None:
            continue  # no prediction on this frame
        predictions += 1
        if (predictions - 1) % query_every:
            continue
        plan: Plan | None
        try:
            plan = spr_frame_plan(frame)
        except PlanError as err:
            fail(LogFormatError(path, lineno, f"{where}: bad prediction: {err}"))
            plan = None
        step = timestep if isinstance(timestep, int) and not isinstance(timestep, bool) else None
        queries.append(
            QueryRecord(len(queries), step, None, None, plan, None, bool(frame.get("reset_mode")), lineno)
        )
    success = meta.get("success")
    if success is None and any_done_field:
        success = seen_done
    yield Episode(
        path.with_suffix("").as_posix(),
        str(path),
        "spr",
        task,
        None if success is None else bool(success),
        last_step + 1 if last_step >= 0 else (frame_count or None),
        tuple(queries),
        {k: v for k, v in meta.items() if k not in ("task", "instruction", "success")},
    )
