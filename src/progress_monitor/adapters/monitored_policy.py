"""``MonitoredPolicy``: the monitor around an openpi-style policy (``infer(obs) -> dict``).

The wrapper sits where openpi's ``ActionChunkBroker`` sits: it forwards ``reset()``, rewrites the
prompt of every model call to the monitor's instruction, reads the answer from the result, steps
the monitor and adds its :class:`~progress_monitor.monitor.Decision` to the result.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from progress_monitor.errors import StateError
from progress_monitor.monitor import Decision, ProgressMonitor
from progress_monitor.plan import Plan

__all__ = ["AnswerReader", "MonitoredPolicy", "read_answer"]

Answer = str | Plan | None
AnswerReader = str | Callable[[Mapping[str, Any]], Answer]
"""Where the answer is in a policy's result: a key, or a function of the result."""


def read_answer(result: Mapping[str, Any], reader: AnswerReader) -> Answer:
    """The answer (text, :class:`Plan` or ``None``) that ``reader`` finds in ``result``.

    Example:
        >>> read_answer({"text": "The number of subtasks is 1."}, "text")
        'The number of subtasks is 1.'
    """
    value = result.get(reader) if isinstance(reader, str) else reader(result)
    if value is not None and not isinstance(value, (str, Plan)):
        raise TypeError(f"the answer must be a str, a Plan or None, actual type: {type(value).__name__}")
    return value


def _rows(actions: Any) -> list[Any]:
    try:
        return list(actions)
    except TypeError:
        raise TypeError(
            f"the actions must be a sequence of rows, actual type: {type(actions).__name__}"
        ) from None


class MonitoredPolicy:
    """Makes any openpi-style policy (or plain callable ``obs -> dict``) progress-aware.

    Each model call gets ``obs[prompt_key]`` = the monitor's instruction (the task, or
    ``return to initial position`` during a rewind); the answer is read from the result with
    ``answer`` and the monitor's :class:`Decision` is added as ``result[decision_key]``.

    Two ways to run it:

    - ``action_horizon=None`` (default): every :meth:`infer` is one model query and returns the whole
      result. When a decision says ``drop_queued_actions``, the wrapped policy's own
      ``drop_queued_actions()`` (if it has one) is called; your loop should drop its queue too.
    - ``action_horizon=k``: the wrapper is also the action-chunk broker. :meth:`infer` returns one
      action at a time (``result[actions_key]`` is a single row), querying the model when the first
      ``k`` actions of the last chunk are spent. When a rewind starts, the chunk just planned (by a
      policy that lost progress) is dropped and the model is queried again at once with the rewind
      instruction; with ``rewind.mode="reverse_replay"`` the recovery actions are queued instead.
      ``result[decision_key]`` is the latest query's decision.

    Args:
        policy: an object with ``infer(obs) -> dict`` (and optionally ``reset()``), or a callable.
        monitor: the monitor (default: ``ProgressMonitor.from_preset("paper")``).
        answer: the result key holding the answer text or plan, or a function of the result.
        prompt_key: the observation key of the instruction.
        decision_key: the result key the decision is stored under.
        actions_key: the result key of the action chunk (broker mode).
        action_horizon: actions executed per chunk; ``None`` disables brokering.
        on_query: called after every model query with its result (decision included), also for a
            query whose chunk is dropped; the place to log queries (:class:`RolloutLogWriter`).

    Example:
        >>> def policy(obs):  # a fake model: the count rises, as after a dropped object
        ...     policy.calls = getattr(policy, "calls", 0) + 1
        ...     return {"text": f"The number of subtasks is {min(policy.calls, 2)}.", "actions": [[0.0] * 7]}
        >>> monitored = MonitoredPolicy(policy)
        >>> monitored.reset("put the bowl on the plate")
        >>> [monitored.infer({})["progress_monitor"].instruction for _ in range(3)][-1]
        'return to initial position'
    """

    def __init__(
        self,
        policy: Any,
        monitor: ProgressMonitor | None = None,
        *,
        answer: AnswerReader = "text",
        prompt_key: str = "prompt",
        decision_key: str = "progress_monitor",
        actions_key: str = "actions",
        action_horizon: int | None = None,
        on_query: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        infer = getattr(policy, "infer", None)
        if infer is None and not callable(policy):
            raise TypeError(
                f"policy must have infer(obs) or be callable, actual type: {type(policy).__name__}"
            )
        if action_horizon is not None and (
            isinstance(action_horizon, bool) or not isinstance(action_horizon, int) or action_horizon < 1
        ):
            raise ValueError(
                f"action_horizon must be an integer >= 1 or None, actual value: {action_horizon!r}"
            )
        self.policy = policy
        self._call: Callable[[dict[str, Any]], Any] = infer if infer is not None else policy
        self.monitor = ProgressMonitor.from_preset("paper") if monitor is None else monitor
        self.answer = answer
        self.prompt_key = prompt_key
        self.decision_key = decision_key
        self.actions_key = actions_key
        self.action_horizon = action_horizon
        self.on_query = on_query
        self.queries = 0
        """Model queries made since :meth:`reset`."""
        self._started = False
        self._queue: list[Any] = []
        self._executed: list[Any] = []
        self._recovering = False
        self._last: dict[str, Any] = {}
        self.decision: Decision | None = None
        """The latest decision (``None`` before the first query of an episode)."""

    def reset(self, instruction: str | None = None) -> None:
        """Start an episode: reset the wrapped policy and the queue; the monitor gets ``instruction``,
        or else ``obs[prompt_key]`` of the next :meth:`infer`."""
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()
        self._queue, self._executed, self._last = [], [], {}
        self._recovering = False
        self.decision = None
        self.queries = 0
        self._started = instruction is not None
        if instruction is not None:
            self.monitor.reset(instruction)

    def _start(self, obs: Mapping[str, Any]) -> None:
        instruction = obs.get(self.prompt_key)
        if not isinstance(instruction, str):
            raise StateError(
                f"MonitoredPolicy needs the task instruction: call reset(instruction) or put it in "
                f"obs[{self.prompt_key!r}]"
            )
        self.monitor.reset(instruction)
        self._started = True

    def _query(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        result = self._call({**obs, self.prompt_key: self.monitor.instruction})
        if not isinstance(result, Mapping):
            raise TypeError(f"the policy must return a dict, actual type: {type(result).__name__}")
        # In broker mode the actions really executed since the last query are known (maybe none);
        # otherwise the monitor takes the answer's own chunk as executed.
        executed = self._executed if self.action_horizon is not None else None
        self._executed = []
        decision = self.monitor.step(read_answer(result, self.answer), executed_actions=executed)
        self.decision = decision
        if decision.drop_queued_actions:
            drop = getattr(self.policy, "drop_queued_actions", None)
            if callable(drop):
                drop()
        self.queries += 1
        out = {**result, self.decision_key: decision}
        if self.on_query is not None:
            self.on_query(out)
        return out

    def infer(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        """One model query (or, in broker mode, one action); see the class docs."""
        if not self._started:
            self._start(obs)
        if self.action_horizon is None:
            return self._query(obs)
        if not self._queue:
            result = self._query(obs)
            decision: Decision = result[self.decision_key]
            # Recovery actions undo the executed ones: they are not recorded as executed themselves.
            self._recovering = decision.recovery_actions is not None
            if decision.recovery_actions is not None:
                chunk: Sequence[Any] = decision.recovery_actions
            else:
                if decision.rewind_started:
                    result = self._query(obs)  # the rewind instruction acts at once
                chunk = _rows(result.get(self.actions_key, ()))[: self.action_horizon]
            self._queue = list(chunk)
            self._last = {k: v for k, v in result.items() if k != self.actions_key}
            if not self._queue:
                raise ValueError(f"the policy returned no actions under {self.actions_key!r}")
        action = self._queue.pop(0)
        if not self._recovering:
            self._executed.append([float(v) for v in action])
        return {**self._last, self.actions_key: action, self.decision_key: self.decision}

    __call__ = infer

    @property
    def queued_actions(self) -> int:
        """Actions left in the broker's queue."""
        return len(self._queue)

    def drop_queued_actions(self) -> None:
        """Forget the queued actions: the next :meth:`infer` queries the model."""
        self._queue = []
