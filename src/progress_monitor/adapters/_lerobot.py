"""``MonitoredLeRobotPolicy``: the monitor around a LeRobot-style policy, without importing lerobot.

A LeRobot policy has ``select_action(batch)`` (one action, from an internal queue),
``predict_action_chunk(batch)`` (a whole chunk, shape ``(batch, steps, dim)``) and ``reset()``; the
task string is ``batch["task"]``. The wrapper keeps one :class:`~progress_monitor.ChunkBroker`
(and one monitor) per environment of the batch, so it sees every model query of every environment,
rewrites each environment's task, and flushes an environment's queue when its instruction changes.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from progress_monitor._broker import ChunkBroker, QueryInfo, Served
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
)

__all__ = ["MonitoredLeRobotPolicy"]

LeRobotAnswer = str | Callable[[Any, Any], Any]
"""Where the answer is: an attribute of the policy (set by its last query), or
``function(policy, chunk) -> answer``; with several environments, a list of one answer each."""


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


def _batch_size(chunk: Any) -> int:
    shape = getattr(chunk, "shape", None)
    return int(shape[0]) if shape is not None else len(chunk)


def _copy(batch_item: Any) -> Any:
    for name in ("clone", "copy"):
        method = getattr(batch_item, name, None)
        if callable(method):
            return method()
    return list(batch_item)


class MonitoredLeRobotPolicy:
    """Makes a LeRobot-style policy progress-aware, with one monitor per environment of the batch.

    Args:
        policy: has ``predict_action_chunk(batch)`` and ``reset()``; other attributes pass through
            (methods that return the policy itself, such as ``.eval()`` and ``.to(device)``, return
            the wrapper, so ``policy = policy.to(device)`` keeps the monitor).
        monitor: the monitor of the first environment (default:
            ``ProgressMonitor(MonitorConfig.preset("paper"))``);
            the other environments get copies of it.
        answer: the policy attribute holding the last answer (text or plan; a list of one per
            environment for a batch), or ``function(policy, chunk) -> answer``.
        task_key: the batch key of the task: a ``str`` (one environment) or a list of one per environment.
        n_action_steps: actions used per chunk (default: ``policy.config.n_action_steps`` if set,
            else the whole chunk).
        to_action: turns a recovery action (a tuple of floats, ``rewind.mode="reverse_replay"``) into
            what ``select_action`` returns for one environment (e.g. a ``(1, dim)`` tensor); default:
            unchanged (a tensor batch gets ``new_tensor``).
        on_query: called with a :class:`~progress_monitor.QueryInfo` after every model query
            of every environment (``info.env`` is its index), also for a query whose chunk is dropped.
        on_new_prompt: a task that changes mid-episode starts a new episode for that environment
            (``"reset"``) or raises (``"raise"``).
        missing_answer_limit: with ``answer`` an attribute, queries in a row without it before
            :class:`~progress_monitor.StateError` (the first one warns); ``None``: warn only.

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
        on_query: Callable[[QueryInfo], None] | None = None,
        on_new_prompt: NewPromptPolicy = "reset",
        missing_answer_limit: int | None = 5,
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
        first = ProgressMonitor(MonitorConfig.preset("paper")) if monitor is None else monitor
        self._template = copy.deepcopy(first)  # copied, fresh, for the other environments
        self.monitors: list[ProgressMonitor] = [first]
        self.answer = answer
        self.task_key = task_key
        self.n_action_steps = n_action_steps
        self.to_action = to_action
        self.on_query = on_query
        self.on_new_prompt = check_new_prompt_policy(on_new_prompt)
        self.brokers: list[ChunkBroker] = []
        self._watch = AnswerWatch(
            "MonitoredLeRobotPolicy", f"policy attribute {answer!r}", missing_answer_limit
        )
        self._batch_item: Any = None  # a step item of the last chunk: the shape of a batched action

    @property
    def monitor(self) -> ProgressMonitor:
        """The first environment's monitor."""
        return self.monitors[0]

    @property
    def decision(self) -> Decision | None:
        """The first environment's latest decision (``None`` before its first query)."""
        return self.brokers[0].decision if self.brokers else None

    @property
    def decisions(self) -> tuple[Decision | None, ...]:
        """Every environment's latest decision."""
        return tuple(b.decision for b in self.brokers)

    @property
    def queries(self) -> int:
        """Model queries of the first environment since its episode started."""
        return self.brokers[0].queries if self.brokers else 0

    @property
    def queued_actions(self) -> int:
        """Actions left in the first environment's queue."""
        return self.brokers[0].queued_actions if self.brokers else 0

    def __getattr__(self, name: str) -> Any:
        # Only called for attributes not found here: config, device... come from the policy.
        if name in ("policy", "brokers", "monitors") or name.startswith("__"):
            raise AttributeError(name)
        return pass_through(self, self.policy, name)

    def reset(self, instruction: str | Sequence[str] | None = None) -> None:
        """Reset the policy and every queue; each environment's monitor gets its task from
        ``instruction`` (a str, or one per environment) or else from the next batch."""
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()
        self.brokers = []
        if instruction is not None:
            tasks = [instruction] if isinstance(instruction, str) else list(instruction)
            self._start(tasks)

    def _broker(self, env: int) -> ChunkBroker:
        while len(self.monitors) <= env:
            self.monitors.append(copy.deepcopy(self._template))
        return ChunkBroker(
            self.monitors[env],
            action_horizon=self.n_action_steps,
            on_query=self.on_query,
            to_row=lambda item: [float(v) for v in item[env]],
            env=env,
        )

    def _start(self, tasks: list[str]) -> None:
        for env, task in enumerate(tasks):
            if env == len(self.brokers):
                self.brokers.append(self._broker(env))
            self.brokers[env].reset(task)

    def _tasks(self, batch: Mapping[str, Any]) -> list[str]:
        task = batch.get(self.task_key)
        tasks = list(task) if isinstance(task, (list, tuple)) else [task]
        if not tasks or not all(isinstance(t, str) for t in tasks):
            raise StateError(
                "MonitoredLeRobotPolicy needs the task: call reset(instruction) or put it in "
                f"batch[{self.task_key!r}]"
            )
        return [str(t) for t in tasks]

    def _episodes(self, batch: Mapping[str, Any]) -> None:
        """Start the episodes the batch names: at the first batch, and for a task that changed."""
        task = batch.get(self.task_key)
        if task is None and self.brokers:
            return
        tasks = self._tasks(batch)
        if self.brokers and len(tasks) != len(self.brokers):
            raise ValueError(
                f"batch[{self.task_key!r}] must hold one task per environment ({len(self.brokers)}), "
                f"actual length: {len(tasks)}"
            )
        if not self.brokers:
            self._start(tasks)
            return
        for env, (broker, prompt) in enumerate(zip(self.brokers, tasks, strict=True)):
            rewind = self.monitors[env].config.rewind.instruction
            if is_new_prompt(prompt, broker.task, broker.instruction, rewind):
                if self.on_new_prompt == "raise":
                    raise new_prompt_error("MonitoredLeRobotPolicy", broker.task, prompt)
                broker.reset(prompt)

    def _answers(self, chunk: Any, envs: int) -> list[Any]:
        if isinstance(self.answer, str):
            present = hasattr(self.policy, self.answer)
            names = getattr(self.policy, "__dict__", {})
            self._watch.seen(present, [n for n in names if not n.startswith("_")])
            value = getattr(self.policy, self.answer, None)
        else:
            value = self.answer(self.policy, chunk)
        values = list(value) if isinstance(value, (list, tuple)) else [value]
        if len(values) != envs:
            raise ValueError(
                f"with {envs} environments the answer must be a list of {envs} answers, "
                f"actual value: {value!r:.80}"
            )
        for v in values:
            if v is not None and not isinstance(v, (str, Plan)):
                raise TypeError(f"the answer must be a str, a Plan or None, actual type: {type(v).__name__}")
        return values

    def _call(self, batch: Mapping[str, Any]) -> tuple[Any, list[Any]]:
        task = batch.get(self.task_key)
        instructions = [b.instruction for b in self.brokers]
        rewritten: Any = instructions if isinstance(task, (list, tuple)) else instructions[0]
        chunk = self.policy.predict_action_chunk({**batch, self.task_key: rewritten})
        envs = _batch_size(chunk)
        if envs != len(self.brokers):
            raise ValueError(
                f"the action chunk holds {envs} environments but batch[{self.task_key!r}] names "
                f"{len(self.brokers)}: give one task per environment"
            )
        return chunk, self._answers(chunk, envs)

    def _after(self, decisions: Sequence[Any]) -> None:
        if any(d is not None and d.drop_queued_actions for d in decisions):
            drop = getattr(self.policy, "drop_queued_actions", None)
            if callable(drop):
                drop()

    def predict_action_chunk(self, batch: Mapping[str, Any]) -> Any:
        """One model query for every environment with its monitor's instruction as the task; steps
        every monitor (the caller executes the chunk: each monitor takes its answer's own actions)."""
        self._episodes(batch)
        chunk, answers = self._call(batch)
        decisions = [b.observe(a, result=chunk) for b, a in zip(self.brokers, answers, strict=True)]
        for broker, decision in zip(self.brokers, decisions, strict=True):
            if decision is not None and decision.drop_queued_actions:
                broker.drop_queued_actions()
        self._after(decisions)
        return chunk

    def select_action(self, batch: Mapping[str, Any]) -> Any:
        """The next action of every environment; queries the model when an environment's queue is empty.

        When an environment's rewind starts, the chunk just planned for it is dropped and the model
        is queried again at once under the rewind instruction (or its recovery actions are queued,
        in reverse-replay mode); the other environments keep their queues.
        """
        self._episodes(batch)
        need = [env for env, b in enumerate(self.brokers) if b.needs_query]
        while need:
            chunk, answers = self._call(batch)
            steps = _chunk_steps(chunk)
            if steps:
                self._batch_item = steps[0]
            decisions = [self.brokers[env].receive(answers[env], steps, result=chunk) for env in need]
            self._after(decisions)
            need = [env for env in need if self.brokers[env].needs_query]
        return self._merge([b.next() for b in self.brokers])

    def _merge(self, served: list[Served]) -> Any:
        convert = self.to_action or (lambda a: a)
        if len(served) == 1:
            return convert(served[0].action) if served[0].recovery else served[0].action
        first = served[0].action
        if all(s.action is first and not s.recovery for s in served):
            return first  # every environment on the same step of the same chunk
        out = _copy(self._batch_item)
        for env, s in enumerate(served):
            if s.recovery:
                value = convert(s.action)
                if self.to_action is None and hasattr(out, "new_tensor"):
                    value = out.new_tensor(value)
                out[env] = value
            else:
                out[env] = s.action[env]
        return out

    def drop_queued_actions(self) -> None:
        """Forget every queued action (and the policy's own, if it has the method)."""
        for broker in self.brokers:
            broker.drop_queued_actions()
        drop = getattr(self.policy, "drop_queued_actions", None)
        if callable(drop):
            drop()
