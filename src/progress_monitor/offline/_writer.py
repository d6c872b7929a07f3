"""``RolloutLogWriter``: writes our per-query JSONL rollout log, atomically.

The schema is in :mod:`progress_monitor.offline._logs` and ``docs/integration.md``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from progress_monitor._broker import QueryInfo
from progress_monitor._errors import StateError
from progress_monitor._monitor import Decision
from progress_monitor._plan import Plan
from progress_monitor.atomic import temp_path
from progress_monitor.offline._schema import ROLLOUT_FORMAT, ROLLOUT_VERSION

__all__ = ["RolloutLogWriter"]


def _plan_dict(plan: Plan | Mapping[str, Any] | None) -> dict[str, Any] | None:
    if plan is None:
        return None
    if isinstance(plan, Plan):
        return plan.to_dict()
    return dict(Plan.from_dict(plan).to_dict())


def _decision_dict(decision: Decision | Mapping[str, Any] | None) -> dict[str, Any] | None:
    if decision is None:
        return None
    return decision.to_event() if isinstance(decision, Decision) else dict(decision)


class RolloutLogWriter:
    """Writes a per-query JSONL rollout log atomically (a temporary file, renamed on close).

    Readers never see a half-written log: records go to ``.<name>.<pid>.tmp`` beside ``path``,
    which replaces ``path`` on :meth:`close`. An episode still open at close (no
    :meth:`end_episode`) is dropped from the log, so every episode in a log is complete. If the
    ``with`` block raises, the episodes already ended are still kept.

    Args:
        path: the log file to (over)write.
        meta: anything JSON-ready to store in the header (model, config, seed...).

    Example:
        >>> import tempfile, pathlib
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "rollouts.jsonl"
        >>> with RolloutLogWriter(path, meta={"seed": 0}) as log:
        ...     log.write_query("ep0", "open the drawer", query=0, env_step=0,
        ...                     answer="The number of subtasks is 1.")
        ...     log.end_episode("ep0", success=True, length=40)
        >>> from progress_monitor.offline import iter_episodes
        >>> [e.success for e in iter_episodes([path])]
        [True]
    """

    def __init__(self, path: str | Path, *, meta: Mapping[str, Any] | None = None) -> None:
        self.path = Path(path)
        self._tmp = temp_path(self.path)
        self._file: IO[str] | None = open(self._tmp, "w", encoding="utf-8")  # noqa: SIM115
        self._open_id: str | None = None
        self._open_task: str | None = None
        self._open_offset = 0
        self._next_instruction = ""
        self._queries = 0
        self._last_query = -1
        self.episodes = 0
        header = {"type": "header", "format": ROLLOUT_FORMAT, "version": ROLLOUT_VERSION, "meta": meta or {}}
        self._write(header)

    def _write(self, record: Mapping[str, Any]) -> None:
        if self._file is None:
            raise StateError(f"RolloutLogWriter({str(self.path)!r}) is closed")
        self._file.write(json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n")

    def write_query(
        self,
        episode: str,
        task: str,
        *,
        query: int,
        env_step: int | None,
        answer: str | None,
        plan: Plan | Mapping[str, Any] | None = None,
        decision: Decision | Mapping[str, Any] | None = None,
        instruction: str | None = None,
    ) -> None:
        """Record one model query of ``episode``.

        Args:
            episode: the episode id (queries of one episode must be consecutive).
            task: the episode's task instruction.
            query: the 0-based query index; strictly increasing within an episode.
            env_step: the environment step of the query.
            answer: the answer text, or ``None`` if the model gave none.
            plan: the parsed plan (a :class:`Plan` or its ``to_dict()``); default: the plan the
                monitor read (``decision.plan``), else ``None``.
            decision: the monitor's :class:`Decision` (or its event dict) for this query.
            instruction: the instruction the model was given (default: the previous query's
                ``decision.instruction`` in this episode, else ``task``).

        Raises:
            StateError: the writer is closed, another episode is still open, or ``query`` did
                not increase.
        """
        if self._open_id is None:
            if self._file is None:
                raise StateError(f"RolloutLogWriter({str(self.path)!r}) is closed")
            self._open_id, self._open_task = episode, task
            self._open_offset = self._file.tell()
            self._queries, self._last_query = 0, -1
            self._next_instruction = task
        elif episode != self._open_id:
            raise StateError(
                f"end_episode({self._open_id!r}) must come before the queries of episode {episode!r}"
            )
        if isinstance(query, bool) or not isinstance(query, int) or query <= self._last_query:
            raise StateError(
                f"query must be an integer above the previous query ({self._last_query}), "
                f"actual value: {query!r}"
            )
        event = _decision_dict(decision)
        if plan is None and isinstance(decision, Decision):
            plan = decision.plan
        if instruction is None:
            instruction = self._next_instruction
        if event is not None and isinstance(event.get("instruction"), str):
            self._next_instruction = event["instruction"]
        self._write(
            {
                "type": "query",
                "episode": episode,
                "task": task,
                "query": query,
                "env_step": env_step,
                "instruction": instruction,
                "answer": answer,
                "plan": _plan_dict(plan),
                "decision": event,
            }
        )
        self._queries += 1
        self._last_query = query

    def log_query(self, info: QueryInfo) -> None:
        """Record a query an adapter reports: pass ``on_query=log.log_query`` to any adapter.

        The answer is stored as text when it is text (the model's own words), the plan as the
        monitor read it (``Decision.plan``, or the answer itself when it is a plan). End each
        episode with :meth:`end_episode` (``info.episode_id`` names it).
        """
        answer = info.answer if isinstance(info.answer, str) else None
        plan = getattr(info.decision, "plan", None)
        if plan is None and isinstance(info.answer, Plan):
            plan = info.answer
        decision = info.decision if isinstance(info.decision, (Decision, Mapping)) else None
        self.write_query(
            info.episode_id,
            info.task,
            query=info.query,
            env_step=info.env_step,
            answer=answer,
            plan=plan,
            decision=decision,
            instruction=info.instruction,
        )

    def end_episode(
        self, episode: str, *, success: bool | None, length: int | None, task: str | None = None, **extra: Any
    ) -> None:
        """Close ``episode`` with its outcome; ``extra`` keys are stored under ``"extra"``.

        Raises:
            StateError: ``episode`` is not the open episode (an episode with no query may be ended
                directly: pass its ``task``).
        """
        if self._open_id is None:
            if task is None:
                raise StateError(f"episode {episode!r} has no query: give its task to end_episode")
            self._open_task = task
        elif episode != self._open_id:
            raise StateError(f"episode {self._open_id!r} is open; cannot end episode {episode!r}")
        self._write(
            {
                "type": "episode",
                "episode": episode,
                "task": self._open_task if task is None else task,
                "success": None if success is None else bool(success),
                "length": length,
                "queries": self._queries,
                "extra": extra,
            }
        )
        self._open_id, self._queries, self._last_query = None, 0, -1
        self.episodes += 1

    def close(self) -> None:
        """Drop an unfinished episode, flush, and move the log into place (idempotent)."""
        file = self._file
        if file is None:
            return
        if self._open_id is not None:
            file.seek(self._open_offset)
            file.truncate()
            self._open_id = None
        file.flush()
        os.fsync(file.fileno())
        file.close()
        self._file = None
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        """Discard everything written; ``path`` is left untouched."""
        if self._file is not None:
            self._file.close()
            self._file = None
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> RolloutLogWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
