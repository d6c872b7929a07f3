"""The reader of the public SPR per-frame logs (see :mod:`progress_monitor.offline._logs`).

How the public evaluation (TingjunDai/SPRVLA, ``experiments/libero/run_libero_eval_vllm.py``,
``eval_libero`` and ``annotate_frame``) fills a log, and how it is read back:

- **one frame per executed action**: every frame of an action chunk repeats its query's
  prediction, and a failed model call logs one all-null frame. Frames are grouped into runs of
  identical predictions (same count, trajectory, subtask points and reset state); the number of
  frames per query ``K`` is the greatest common divisor of the lengths of the runs that are neither
  the last one (cut short by ``done``) nor all-null, unless given. A run of ``L`` frames is
  ``L // K`` queries, plus one for a remainder (the chunk cut at ``done``), or, for all-null
  frames, one failed query per remaining frame. When no run tells, ``K`` of an earlier log of the
  same reading is used, else each run is one query. What was used is in ``Episode.extra``.
- **reset state one query ahead**: the prompt state is updated after the answer and before the
  frames are annotated, so query ``q`` was answered under the rewind prompt exactly when the frames
  of query ``q - 1`` carry ``reset_mode: true`` (the triggering query's frames already do, with
  ``reset_counter: 0``; the last rewind query's frames carry ``false``).
- a frame whose annotation failed (``{"timestep", "error"}``) belongs to the run it interrupts.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from progress_monitor._rewind import REWIND_INSTRUCTION
from progress_monitor.offline._readers import _json_line, _json_lines, _missing, _text
from progress_monitor.offline._schema import (
    _SPR_REQUIRED,
    Episode,
    LogFormatError,
    PartialRecordError,
    QueryRecord,
    spr_frame_reading,
)

__all__ = ["SprReadState", "read_spr"]

Fail = Callable[[LogFormatError], None]
_KEY_FIELDS: Final = ("subtask_count", "trajectory", "subtask_points", "reset_mode", "reset_counter")


@dataclass
class SprReadState:
    """What one reading of many SPR logs carries from file to file: the last ``K`` inferred."""

    frames_per_query: int | None = None
    inferred: dict[int, int] = field(default_factory=dict)  # K -> logs it was inferred from


@dataclass
class _Run:
    key: str
    start: int  # index of its first frame among the valid frames
    lineno: int
    frame: Mapping[str, Any]
    null: bool
    length: int = 1


def _whole_json(path: Path) -> Any:
    """The file as one JSON value; raises ``ValueError`` naming what is wrong with it."""
    try:
        return _json_line(path.read_bytes())
    except ValueError as err:
        raise ValueError(str(err).replace(" at column", " (the whole file) at column", 1)) from None


def _spr_frames(path: Path, fail: Fail) -> tuple[Mapping[str, Any], Iterator[tuple[int, Any]]] | None:
    """The file's metadata and frames; ``None`` (reported) when it holds no SPR log at all."""
    with open(path, "rb") as file:
        first = next((line for line in file if line.strip()), b"")
    if first.lstrip()[:1] == b"{":
        try:
            json.loads(first)
        except (ValueError, RecursionError):
            pass  # a pretty-printed object (or a bad first line): read as a whole below
        else:
            try:
                whole = _whole_json(path)
            except ValueError:
                return {}, iter(_json_lines(path, fail))  # JSON Lines of frames
            if isinstance(whole, dict) and "frames" not in whole:
                return {}, iter([(1, whole)])
    try:
        data = _whole_json(path)
    except ValueError as err:
        fail(LogFormatError(path, 0, str(err)))
        return None
    if isinstance(data, dict):
        frames = data.get("frames")
        if not isinstance(frames, list):
            fail(LogFormatError(path, 0, "an SPR log object must hold a 'frames' list"))
            return None
        meta = {k: v for k, v in data.items() if k != "frames"}
        return meta, iter((0, f) for f in frames)
    if not isinstance(data, list):
        fail(
            LogFormatError(
                path, 0, f"an SPR log must be a list of frames, actual type: {type(data).__name__}"
            )
        )
        return None
    return {}, iter((0, f) for f in data)


def _key(frame: Mapping[str, Any]) -> str:
    return json.dumps([frame.get(k) for k in _KEY_FIELDS], sort_keys=True, default=str)


def _is_null(frame: Mapping[str, Any]) -> bool:
    return (
        frame.get("subtask_count") is None
        and frame.get("trajectory") is None
        and not frame.get("subtask_points")
    )


def _frames_per_query(runs: list[_Run], given: int | None, state: SprReadState) -> tuple[int | None, str]:
    if given is not None:
        return given, "given"
    lengths = [r.length for r in runs[:-1] if not r.null]
    if lengths:
        k = math.gcd(*lengths)
        state.frames_per_query = k
        state.inferred[k] = state.inferred.get(k, 0) + 1
        return k, "inferred"
    if state.frames_per_query is not None:
        return state.frames_per_query, "earlier log"
    return None, "unknown: one query per run of identical frames"


def _split(run: _Run, k: int | None, last: bool, notes: list[str]) -> list[int]:
    """The frame offsets (within the run) at which its queries start."""
    if k is None:
        return [0]
    full, rest = divmod(run.length, k)
    starts = [i * k for i in range(full)]
    if rest:
        if run.null:
            starts += [full * k + i for i in range(rest)]  # one frame per failed model call
        else:
            starts.append(full * k)
            if not last:
                notes.append(
                    f"frames {run.start}-{run.start + run.length - 1}: {run.length} identical "
                    f"frames, not a multiple of {k} frames per query"
                )
    return starts


def read_spr(path: Path, fail: Fail, query_every: int | None, state: SprReadState) -> Iterator[Episode]:
    """The episode of one public SPR per-frame log (one file, one episode)."""
    read = _spr_frames(path, fail)
    if read is None:  # the file holds no SPR log: no episode (not one empty episode)
        return
    meta, frames = read
    runs: list[_Run] = []
    seen_done = False
    any_done_field = False
    last_step = -1
    count = 0
    steps: list[int | None] = []
    task = _text(meta.get("task")) or _text(meta.get("instruction"))
    for index, (lineno, frame) in enumerate(frames):
        where = f"frame {index}"
        if not isinstance(frame, dict):
            fail(LogFormatError(path, lineno, f"{where} must be a JSON object, actual value: {frame!r:.60}"))
            continue
        if "error" in frame and "timestep" in frame and _missing_any(frame):
            if runs:  # annotate_frame failed: the frame belongs to the chunk it interrupts
                runs[-1].length += 1
                steps.append(_step(frame["timestep"]))
                count += 1
            continue
        problem = _missing(frame, _SPR_REQUIRED)
        if problem is not None:
            fail(LogFormatError(path, lineno, f"{where}: {problem}"))
            continue
        step = _step(frame["timestep"])
        if step is not None:
            last_step = max(last_step, step)
        steps.append(step)
        if "done" in frame:
            any_done_field = True
            seen_done = seen_done or bool(frame["done"])
        task = task or _text(frame.get("task")) or _text(frame.get("instruction"))
        key = _key(frame)
        if runs and runs[-1].key == key:
            runs[-1].length += 1
        else:
            runs.append(_Run(key, count, lineno, frame, _is_null(frame)))
        count += 1
    k, source = _frames_per_query(runs, query_every, state)
    notes: list[str] = []
    queries: list[QueryRecord] = []
    previous_reset = False
    for i, run in enumerate(runs):
        plan = None if run.null else spr_frame_reading(run.frame)
        if plan is not None and plan.problems:
            detail = "; ".join(plan.problems)
            kept = ", ".join(sorted(plan.present)) or "nothing"
            fail(PartialRecordError(path, run.lineno, f"frame {run.start}: {detail} (kept: {kept})"))
        for offset in _split(run, k, i == len(runs) - 1, notes):
            rewinding = previous_reset
            queries.append(
                QueryRecord(
                    len(queries),
                    steps[run.start + offset],
                    REWIND_INSTRUCTION if rewinding else task,
                    None,
                    plan,
                    None,
                    rewinding,
                    run.lineno,
                )
            )
            previous_reset = bool(run.frame.get("reset_mode"))
    success = meta.get("success")
    if success is None and any_done_field:
        success = seen_done
    extra = {k_: v for k_, v in meta.items() if k_ not in ("task", "instruction", "success")}
    extra["frames_per_query"] = k
    extra["frames_per_query_source"] = source
    if notes:
        extra["notes"] = notes
    yield Episode(
        path.with_suffix("").as_posix(),
        str(path),
        "spr",
        task,
        None if success is None else bool(success),
        last_step + 1 if last_step >= 0 else (count or None),
        tuple(queries),
        extra,
    )


def _step(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _missing_any(frame: Mapping[str, Any]) -> bool:
    return any(name not in frame for name in _SPR_REQUIRED)
