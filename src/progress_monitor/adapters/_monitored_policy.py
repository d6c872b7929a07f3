"""``MonitoredPolicy``: the monitor around an openpi-style policy (``infer(obs) -> dict``).

The wrapper sits where openpi's ``ActionChunkBroker`` sits: it forwards ``reset()``, rewrites the
prompt of every model call to the monitor's instruction, reads the answer from the result, steps
the monitor and adds its :class:`~progress_monitor.Decision` to the result. In broker mode
it *is* the chunk broker (:class:`~progress_monitor.ChunkBroker`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from progress_monitor._broker import ChunkBroker, QueryInfo
from progress_monitor._config import MonitorConfig
from progress_monitor._errors import StateError
from progress_monitor._monitor import Decision, ProgressMonitor
from progress_monitor._plan import Plan
from progress_monitor.adapters._common import (
    AnswerWatch,
    NewPromptPolicy,
    check_new_prompt_policy,
    is_new_prompt,
    new_prompt_error,
    pass_through,
    read_answer,
)

__all__ = ["AnswerReader", "MonitoredPolicy", "read_answer"]

Answer = str | Plan | None
AnswerReader = str | Callable[[Mapping[str, Any]], Answer]
"""Where the answer is in a policy's result: a key, or a function of the result."""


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
    ``answer`` and the monitor's :class:`Decision` is added as ``result[decision_key]``. Other
    attributes (``get_server_metadata()``, ``episode_start()``...) pass through to the policy.

    Two ways to run it:

    - ``action_horizon=None`` (default): every :meth:`infer` is one model query and returns the whole
      result. When a decision says ``drop_queued_actions``, the wrapped policy's own
      ``drop_queued_actions()`` (if it has one) is called; your loop should drop its queue too.
    - ``action_horizon=k``: the wrapper is the action-chunk broker. :meth:`infer` returns one
      action at a time, with every array of the result whose first dimension is the chunk length
      sliced at that action (as openpi's ``ActionChunkBroker`` slices the whole result), querying
      the model when the first ``k`` actions of the last chunk are spent. When a rewind starts,
      the chunk just planned is dropped and the model is queried again at once with the rewind
      instruction; with ``rewind.mode="reverse_replay"`` the recovery actions are served instead,
      and the monitor records the actions actually served. ``result[decision_key]`` is the latest
      query's decision.

    **Episodes.** :meth:`reset` starts one. openpi's LIBERO example never calls ``reset`` and sends
    the task as ``obs["prompt"]`` with every ``infer``: a prompt that is neither the episode's task
    nor the monitor's own instruction starts a new episode (``on_new_prompt="reset"``: the policy's
    ``reset()`` is called too) or raises (``"raise"``). Episodes of the *same* task cannot be told
    apart this way: call :meth:`reset` between them.

    Args:
        policy: an object with ``infer(obs) -> dict`` (and optionally ``reset()``), or a callable.
        monitor: the monitor (default: ``ProgressMonitor(MonitorConfig.preset("paper"))``).
        answer: the result key holding the answer text or plan, or a function of the result.
        prompt_key: the observation key of the instruction.
        decision_key: the result key the decision is stored under.
        actions_key: the result key of the action chunk (broker mode).
        action_horizon: actions executed per chunk; ``None`` disables brokering.
        on_query: called with a :class:`~progress_monitor.QueryInfo` after every model query
            (episode id, query index, env step, answer, decision, raw result), also for a query
            whose chunk is dropped: the place to log (``RolloutLogWriter.log_query``).
        on_new_prompt: ``"reset"`` or ``"raise"`` (see Episodes).
        missing_answer_limit: with ``answer`` a key, queries in a row whose result lacks it before
            :class:`~progress_monitor.StateError` (the first one warns); ``None``: warn only.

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
        on_query: Callable[[QueryInfo], None] | None = None,
        on_new_prompt: NewPromptPolicy = "reset",
        missing_answer_limit: int | None = 5,
    ) -> None:
        infer = getattr(policy, "infer", None)
        if infer is None and not callable(policy):
            raise TypeError(
                f"policy must have infer(obs) or be callable, actual type: {type(policy).__name__}"
            )
        self.policy = policy
        self._call: Callable[[dict[str, Any]], Any] = infer if infer is not None else policy
        self.monitor = ProgressMonitor(MonitorConfig.preset("paper")) if monitor is None else monitor
        self.answer = answer
        self.prompt_key = prompt_key
        self.decision_key = decision_key
        self.actions_key = actions_key
        self.on_new_prompt = check_new_prompt_policy(on_new_prompt)
        self.broker = ChunkBroker(
            self.monitor, action_horizon=action_horizon, on_query=on_query, actions_key=actions_key
        )
        self._watch = AnswerWatch("MonitoredPolicy", f"result key {answer!r}", missing_answer_limit)
        self._episode_id: str | None = None
        self._pending = True

    @property
    def action_horizon(self) -> int | None:
        """Actions executed per chunk (``None``: no brokering)."""
        return self.broker.action_horizon

    @property
    def on_query(self) -> Callable[[QueryInfo], None] | None:
        """The query callback."""
        return self.broker.on_query

    @property
    def queries(self) -> int:
        """Model queries made since the episode started."""
        return self.broker.queries

    @property
    def decision(self) -> Decision | None:
        """The latest decision (``None`` before the first query of an episode)."""
        return self.broker.decision  # type: ignore[no-any-return]

    def __getattr__(self, name: str) -> Any:
        # Only called for attributes not found here: get_server_metadata, episode_start... pass through.
        if name in ("policy", "broker") or name.startswith("__"):
            raise AttributeError(name)
        return pass_through(self, self.policy, name)

    def reset(self, instruction: str | None = None, *, episode_id: str | None = None) -> None:
        """Start an episode: reset the wrapped policy and the queue; the monitor gets ``instruction``,
        or else ``obs[prompt_key]`` of the next :meth:`infer`."""
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()
        self._episode_id = episode_id
        self._pending = instruction is None
        self.broker.decision = None
        self.broker.queries = 0
        self.broker.drop_queued_actions()
        if instruction is not None:
            self.broker.reset(instruction, episode_id=episode_id)

    def _start(self, obs: Mapping[str, Any]) -> None:
        prompt = obs.get(self.prompt_key)
        if self._pending:
            if not isinstance(prompt, str):
                raise StateError(
                    f"MonitoredPolicy needs the task instruction: call reset(instruction) or put it in "
                    f"obs[{self.prompt_key!r}]"
                )
            self.broker.reset(prompt, episode_id=self._episode_id)
            self._pending = False
            return
        broker = self.broker
        rewind = self.monitor.config.rewind.instruction
        if isinstance(prompt, str) and is_new_prompt(prompt, broker.task, broker.instruction, rewind):
            if self.on_new_prompt == "raise":
                raise new_prompt_error("MonitoredPolicy", broker.task, prompt)
            self.reset(prompt)

    def _query(self, obs: Mapping[str, Any]) -> tuple[dict[str, Any], Answer]:
        result = self._call({**obs, self.prompt_key: self.broker.instruction})
        if not isinstance(result, Mapping):
            raise TypeError(f"the policy must return a dict, actual type: {type(result).__name__}")
        if isinstance(self.answer, str):
            self._watch.seen(self.answer in result, result.keys())
        return dict(result), read_answer(result, self.answer)

    def _after(self, decision: Decision | None) -> None:
        if decision is not None and decision.drop_queued_actions:
            drop = getattr(self.policy, "drop_queued_actions", None)
            if callable(drop):
                drop()

    def infer(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        """One model query (or, in broker mode, one action); see the class docs."""
        self._start(obs)
        broker = self.broker
        if broker.action_horizon is None:
            result, answer = self._query(obs)
            decision = broker.observe(answer, result=result)
            self._after(decision)
            return {**result, self.decision_key: decision}
        while broker.needs_query:
            result, answer = self._query(obs)
            if self.actions_key not in result:
                raise ValueError(f"the policy returned no actions under {self.actions_key!r}")
            self._after(broker.receive(answer, _rows(result[self.actions_key]), result=result))
        served = broker.next()
        out = dict(served.result) if isinstance(served.result, Mapping) else {}
        out[self.actions_key] = served.action
        out[self.decision_key] = broker.decision
        return out

    __call__ = infer

    @property
    def queued_actions(self) -> int:
        """Actions left in the broker's queue."""
        return self.broker.queued_actions

    def drop_queued_actions(self) -> None:
        """Forget the queued actions: the next :meth:`infer` queries the model."""
        self.broker.drop_queued_actions()
