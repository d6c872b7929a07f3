"""``MonitoredLeRobotPolicy``: the monitor around a LeRobot-style policy, without importing lerobot.

A LeRobot policy has ``select_action(batch)`` (one action, from an internal queue),
``predict_action_chunk(batch)`` (a whole chunk, shape ``(batch, steps, dim)``) and ``reset()``; the
task string is ``batch["task"]``. The wrapper keeps its own action queue (so it sees every model
query), rewrites the task of each query, and flushes the queue when the instruction changes.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from progress_monitor.errors import StateError
from progress_monitor.monitor import Decision, ProgressMonitor
from progress_monitor.plan import Plan

__all__ = ["MonitoredLeRobotPolicy"]

LeRobotAnswer = str | Callable[[Any, Any], str | Plan | None]
"""Where the answer is: an attribute of the policy (set by its last query), or
``function(policy, chunk) -> answer``."""


def _chunk_steps(chunk: Any) -> list[Any]:
    """The chunk's actions in time order, each keeping the batch dimension (``chunk[:, i]``)."""
    shape = getattr(chunk, "shape", None)
    if shape is not None:
        if len(shape) != 3:
            raise ValueError(
                f"an action chunk must have shape (batch, steps, dim), actual shape: {tuple(shape)}"
            )
        return [chunk[:, i] for i in range(shape[1])]
    rows = list(chunk)
    if (
        not rows
        or not isinstance(rows[0], (list, tuple))
        or not rows[0]
        or not isinstance(rows[0][0], (list, tuple))
    ):
        raise ValueError("an action chunk must be nested (batch, steps, dim)")
    return [[episode[i] for episode in rows] for i in range(len(rows[0]))]


class MonitoredLeRobotPolicy:
    """Makes a LeRobot-style policy progress-aware (one environment, batch size 1).

    Args:
        policy: has ``predict_action_chunk(batch)`` and ``reset()``; other attributes pass through.
        monitor: the monitor (default: ``ProgressMonitor.from_preset("paper")``).
        answer: the policy attribute holding the last answer (text or plan), or
            ``function(policy, chunk) -> answer``.
        task_key: the batch key of the task string (a ``str`` or a one-element list).
        n_action_steps: actions used per chunk (default: ``policy.config.n_action_steps`` if set,
            else the whole chunk).
        to_action: turns a recovery action (a tuple of floats, ``rewind.mode="reverse_replay"``) into
            what ``select_action`` returns (e.g. a batched tensor); default: unchanged.
        on_query: called after every model query with ``(answer, decision)``, also for a query
            whose chunk is dropped; the place to log queries.

    Example:
        >>> class Fake:
        ...     counts = iter([1, 2, 2, 2, 2])
        ...     def reset(self): pass
        ...     def predict_action_chunk(self, batch):
        ...         self.last_answer = f"The number of subtasks is {next(self.counts)}."
        ...         self.task = batch["task"]
        ...         return [[[0.0] * 7] * 2]  # (batch=1, steps=2, dim=7)
        >>> policy = MonitoredLeRobotPolicy(Fake())
        >>> policy.reset()
        >>> _ = [policy.select_action({"task": ["open the drawer"]}) for _ in range(5)]
        >>> policy.policy.task, policy.decision.rewinding
        (['return to initial position'], True)
    """

    def __init__(
        self,
        policy: Any,
        monitor: ProgressMonitor | None = None,
        *,
        answer: LeRobotAnswer = "last_answer",
        task_key: str = "task",
        n_action_steps: int | None = None,
        to_action: Callable[[tuple[float, ...]], Any] | None = None,
        on_query: Callable[[str | Plan | None, Decision], None] | None = None,
    ) -> None:
        if not callable(getattr(policy, "predict_action_chunk", None)):
            raise TypeError(
                f"policy must have predict_action_chunk(batch), actual type: {type(policy).__name__}"
            )
        if n_action_steps is None:
            n_action_steps = getattr(getattr(policy, "config", None), "n_action_steps", None)
        if n_action_steps is not None and (
            isinstance(n_action_steps, bool) or not isinstance(n_action_steps, int) or n_action_steps < 1
        ):
            raise ValueError(
                f"n_action_steps must be an integer >= 1 or None, actual value: {n_action_steps!r}"
            )
        self.policy = policy
        self.monitor = ProgressMonitor.from_preset("paper") if monitor is None else monitor
        self.answer = answer
        self.task_key = task_key
        self.n_action_steps = n_action_steps
        self.to_action = to_action
        self.on_query = on_query
        self.queries = 0
        """Model queries made since :meth:`reset`."""
        self._queue: list[Any] = []
        self._started = False
        self.decision: Decision | None = None
        """The latest decision (``None`` before the first query of an episode)."""

    def __getattr__(self, name: str) -> Any:
        # Only called for attributes not found here: config, device... come from the policy.
        if name == "policy":
            raise AttributeError(name)
        return getattr(self.policy, name)

    def reset(self, instruction: str | None = None) -> None:
        """Reset the policy and the queue; the monitor gets ``instruction`` or the next batch's task."""
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()
        self._queue = []
        self.decision = None
        self.queries = 0
        self._started = instruction is not None
        if instruction is not None:
            self.monitor.reset(instruction)

    @property
    def queued_actions(self) -> int:
        """Actions left in the queue."""
        return len(self._queue)

    def _task(self, batch: Mapping[str, Any]) -> str:
        task = batch.get(self.task_key)
        if isinstance(task, (list, tuple)):
            if len(task) != 1:
                raise ValueError(
                    f"MonitoredLeRobotPolicy monitors one episode: batch[{self.task_key!r}] must hold one "
                    f"task, actual length: {len(task)}"
                )
            task = task[0]
        if not isinstance(task, str):
            raise StateError(
                "MonitoredLeRobotPolicy needs the task: call reset(instruction) or put it in "
                f"batch[{self.task_key!r}]"
            )
        return task

    def _read(self, chunk: Any) -> str | Plan | None:
        if isinstance(self.answer, str):
            value = getattr(self.policy, self.answer, None)
        else:
            value = self.answer(self.policy, chunk)
        if value is not None and not isinstance(value, (str, Plan)):
            raise TypeError(f"the answer must be a str, a Plan or None, actual type: {type(value).__name__}")
        return value

    def _query(self, batch: Mapping[str, Any]) -> tuple[Any, Decision]:
        if not self._started:
            self.monitor.reset(self._task(batch))
            self._started = True
        task = batch.get(self.task_key)
        instruction = self.monitor.instruction
        rewritten = [instruction] if isinstance(task, (list, tuple)) else instruction
        chunk = self.policy.predict_action_chunk({**batch, self.task_key: rewritten})
        answer = self._read(chunk)
        decision = self.monitor.step(answer)
        self.decision = decision
        self.queries += 1
        if self.on_query is not None:
            self.on_query(answer, decision)
        if decision.drop_queued_actions:
            self._queue = []
        return chunk, decision

    def predict_action_chunk(self, batch: Mapping[str, Any]) -> Any:
        """One model query with the monitor's instruction as the task; steps the monitor."""
        return self._query(batch)[0]

    def select_action(self, batch: Mapping[str, Any]) -> Any:
        """The next action; queries the model when the queue is empty.

        When a rewind starts, the chunk just planned is dropped and the model is queried again at
        once under the rewind instruction (or the recovery actions are queued, in reverse-replay mode).
        """
        if not self._queue:
            chunk, decision = self._query(batch)
            if decision.recovery_actions is not None:
                convert = self.to_action or (lambda a: a)
                self._queue = [convert(a) for a in decision.recovery_actions]
            else:
                if decision.rewind_started:
                    chunk, _ = self._query(batch)
                self._queue = _chunk_steps(chunk)[: self.n_action_steps]
            if not self._queue:
                raise ValueError("the policy returned an empty action chunk")
        return self._queue.pop(0)

    def drop_queued_actions(self) -> None:
        """Forget the queued actions (and the policy's own, if it has the method)."""
        self._queue = []
        drop = getattr(self.policy, "drop_queued_actions", None)
        if callable(drop):
            drop()
