"""``ChunkBroker``: a policy's action chunks handed out one action at a time, the monitor at each query.

The one broker every loop of this project uses (the simulation runner, :class:`MonitoredPolicy`,
:class:`MonitoredLeRobotPolicy`), shaped like openpi's ``ActionChunkBroker``: a model query returns
a chunk, the first ``action_horizon`` actions are served one per step, and the model is queried
again when they are spent. On top of that, at every query it:

- steps the monitor with the answer and **the actions actually served since the previous query**
  (what reverse replay must undo; not the whole chunk the model planned);
- on a rewind start, **drops the chunk just planned** (the model had lost progress) and asks for a
  new query at once, under the rewind instruction, once per action;
- in reverse-replay mode, **queues the recovery actions** instead (they are not recorded as served);
- counts each rewind **once** (:attr:`rewinds`), from ``Decision.rewind_started``;
- tells ``on_query`` about the query (:class:`QueryInfo`: the same object in every adapter).

The broker does not call the policy: the adapter queries the model while :attr:`needs_query` is
true, gives the result to :meth:`receive`, then takes actions with :meth:`next`. Serving slices
every array of the result tree whose first dimension is the chunk length, as openpi slices the
whole tree.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from progress_monitor._errors import StateError
from progress_monitor._plan import Plan

__all__ = ["ChunkBroker", "MonitorLike", "QueryInfo", "Served", "slice_tree"]


class MonitorLike(Protocol):
    """What the broker needs of a monitor (:class:`~progress_monitor.ProgressMonitor` fits)."""

    def reset(self, instruction: str) -> None: ...

    def step(self, answer: Any, *, executed_actions: Sequence[Sequence[float]] | None = None) -> Any: ...


@dataclass(frozen=True, slots=True)
class QueryInfo:
    """One model query, as every adapter's ``on_query`` callback receives it.

    Attributes:
        episode_id: the episode (``reset(..., episode_id=...)``, else ``"0"``, ``"1"``... per reset).
        query: the query's index in the episode (0-based; a dropped chunk's query counts).
        env_step: actions served in the episode before this query (``None`` where unknown).
        instruction: the instruction the model was given.
        answer: the answer read (text, plan or ``None``).
        decision: the monitor's decision (``None`` without a monitor).
        result: the policy's raw result (a dict, a chunk...), as the adapter got it.
        planned: actions of the chunk kept for serving (after ``action_horizon``).
        dropped: actions dropped at once because a rewind started at this query.
        env: the environment's index in a batched adapter (0 otherwise).
        task: the episode's task instruction.
    """

    episode_id: str
    query: int
    env_step: int | None
    instruction: str
    answer: str | Plan | None
    decision: Any
    result: Any = None
    planned: int = 0
    dropped: int = 0
    env: int = 0
    task: str = ""


@dataclass(frozen=True, slots=True)
class Served:
    """One served action: the action, the result tree sliced at it, and where it came from."""

    action: Any
    result: Any
    query: int
    index: int
    recovery: bool


def _is_array(value: Any) -> bool:
    shape = getattr(value, "shape", None)
    return isinstance(shape, tuple) and len(shape) >= 1 and hasattr(value, "__getitem__")


def slice_tree(tree: Any, index: int | None, length: int) -> Any:
    """``tree`` with every array whose first dimension is ``length`` replaced by its row ``index``.

    Dicts, lists and tuples are walked; other values are kept. With ``index=None`` those arrays
    are left out instead (dict entries removed), for values that no longer match a row.

    Example:
        >>> class A:  # anything with a shape and indexing, like a numpy array
        ...     shape = (3, 2)
        ...     def __getitem__(self, i): return f"row {i}"
        >>> slice_tree({"actions": A(), "meta": {"x": A(), "n": 3}}, 1, 3)
        {'actions': 'row 1', 'meta': {'x': 'row 1', 'n': 3}}
    """
    if _is_array(tree):
        if tree.shape[0] != length:
            return tree
        return None if index is None else tree[index]
    if isinstance(tree, Mapping):
        out = {}
        for key, value in tree.items():
            if index is None and _is_array(value) and value.shape[0] == length:
                continue
            out[key] = slice_tree(value, index, length)
        return out
    if isinstance(tree, (list, tuple)):
        items = [slice_tree(v, index, length) for v in tree]
        return type(tree)(items) if isinstance(tree, tuple) and not hasattr(tree, "_fields") else items
    return tree


def _float_row(action: Any) -> list[float]:
    return [float(v) for v in action]


class ChunkBroker:
    """Serves action chunks one action at a time and runs the monitor at every model query.

    Args:
        monitor: the monitor, or ``None`` to broker chunks without one.
        action_horizon: actions served per chunk (``None``: the whole chunk).
        on_query: called with a :class:`QueryInfo` after every model query.
        to_row: turns a served action into the float row the monitor records (default:
            ``[float(v) for v in action]``).
        actions_key: where the actions are in a result tree (a ``Mapping`` result), to serve the
            action itself there.
        env: the environment index reported in :class:`QueryInfo` (batched adapters).

    Example:
        >>> from progress_monitor import MonitorConfig, ProgressMonitor
        >>> broker = ChunkBroker(ProgressMonitor(MonitorConfig.preset("paper")), action_horizon=2)
        >>> broker.reset("lift the cube")
        >>> served = []
        >>> for count in [1, 2, 2]:
        ...     while broker.needs_query:
        ...         _ = broker.receive(f"The number of subtasks is {count}.", [[0.0] * 7] * 4)
        ...     served += [broker.next(), broker.next()]
        >>> broker.instruction, broker.rewinds, broker.env_step
        ('return to initial position', 1, 6)
    """

    def __init__(
        self,
        monitor: MonitorLike | None,
        *,
        action_horizon: int | None = None,
        on_query: Callable[[QueryInfo], None] | None = None,
        to_row: Callable[[Any], Sequence[float]] | None = None,
        actions_key: str = "actions",
        env: int = 0,
    ) -> None:
        if action_horizon is not None and (
            isinstance(action_horizon, bool) or not isinstance(action_horizon, int) or action_horizon < 1
        ):
            raise ValueError(
                f"action_horizon must be an integer >= 1 or None, actual value: {action_horizon!r}"
            )
        self.monitor = monitor
        self.action_horizon = action_horizon
        self.on_query = on_query
        self.to_row = _float_row if to_row is None else to_row
        self.actions_key = actions_key
        self.env = env
        self.episodes = 0
        """Episodes started (resets)."""
        self.episode_id = ""
        self.task = ""
        self.instruction = ""
        """The instruction for the next model query."""
        self.decision: Any = None
        """The latest decision (``None`` before the first query of an episode)."""
        self.queries = 0
        self.env_step = 0
        """Actions served since :meth:`reset`."""
        self.rewinds = 0
        """Rewinds started since :meth:`reset` (a reverse replay counts), each counted once."""
        self._queue: deque[tuple[Any, Any, int, int]] = deque()  # action, result, query, index
        self._executed: list[list[float]] = []
        self._recovering = False
        self._requeried = False
        self._started = False

    def reset(self, instruction: str, *, episode_id: str | None = None) -> None:
        """Start an episode under ``instruction``: resets the monitor, the queue and the counters."""
        if not isinstance(instruction, str):
            raise TypeError(f"instruction must be a str, actual type: {type(instruction).__name__}")
        if self.monitor is not None:
            self.monitor.reset(instruction)
        self.episode_id = str(self.episodes) if episode_id is None else str(episode_id)
        self.episodes += 1
        self.task = self.instruction = instruction
        self.decision = None
        self.queries = self.env_step = self.rewinds = 0
        self._queue.clear()
        self._executed = []
        self._recovering = self._requeried = False
        self._started = True

    @property
    def started(self) -> bool:
        """Whether :meth:`reset` has been called."""
        return self._started

    @property
    def needs_query(self) -> bool:
        """Whether the model must be queried before the next action (the queue is empty)."""
        return not self._queue

    @property
    def queued_actions(self) -> int:
        """Actions left in the queue."""
        return len(self._queue)

    def drop_queued_actions(self) -> int:
        """Forget the queued actions (the next :meth:`next` needs a query); returns how many."""
        dropped = len(self._queue)
        self._queue.clear()
        return dropped

    def observe(
        self,
        answer: str | Plan | None,
        *,
        result: Any = None,
        executed_actions: Sequence[Sequence[float]] | None = None,
        env_step: int | None = None,
    ) -> Any:
        """One model query whose actions the caller executes itself (nothing is queued); returns
        the decision.

        Args:
            answer: the answer.
            result: the raw result, for ``on_query``.
            executed_actions: the actions executed since the previous query, if the caller knows
                them (default: the monitor takes the answer's own chunk as executed).
            env_step: the environment step of the query, for ``on_query``.
        """
        self._check("observe")
        decision = self._step(
            answer, None if executed_actions is None else [list(a) for a in executed_actions]
        )
        self._report(answer, decision, result, 0, 0, env_step)
        return decision

    def receive(self, answer: str | Plan | None, actions: Sequence[Any], *, result: Any = None) -> Any:
        """Give the broker one model query's answer and action chunk; returns the decision.

        ``actions`` is the chunk in time order (any sequence: rows, or per-step batch items).
        Afterwards :attr:`needs_query` says whether the model must be queried again at once (a
        rewind started and the chunk was dropped).

        Raises:
            StateError: before :meth:`reset`, or while actions are still queued.
            ValueError: the chunk is empty (and no rewind dropped it).
        """
        self._check("receive")
        if self._queue:
            raise StateError(f"ChunkBroker.receive() called with {len(self._queue)} actions still queued")
        chunk = list(actions)
        kept = chunk[: self.action_horizon]
        executed, self._executed = self._executed, []
        query = self.queries
        decision = self._step(answer, executed)
        recovery = getattr(decision, "recovery_actions", None)
        dropped = 0
        if recovery:
            items = [(a, result, query, i) for i, a in enumerate(recovery)]
        elif getattr(decision, "rewind_started", False) and not self._requeried:
            items, dropped = [], len(kept)  # planned while progress was lost: query again at once
        elif not kept:
            raise ValueError("the policy returned an empty action chunk")
        else:
            items = [(a, result, query, i) for i, a in enumerate(kept)]
        self._recovering = bool(recovery)
        self._requeried = not items
        self._length = len(chunk)
        self._queue.extend(items)
        self._report(answer, decision, result, len(items), dropped, self.env_step)
        return decision

    def next(self) -> Served:
        """The next action (and the result tree sliced at it).

        Raises:
            StateError: the queue is empty: query the model first (see :attr:`needs_query`).
        """
        if not self._queue:
            raise StateError("ChunkBroker.next() called with no queued action: query the model first")
        action, result, query, index = self._queue.popleft()
        if not self._recovering:  # recovery actions undo the served ones: never recorded themselves
            self._executed.append(list(self.to_row(action)))
        self.env_step += 1
        self._requeried = False
        sliced = slice_tree(result, None if self._recovering else index, self._length)
        if isinstance(sliced, dict) and self.actions_key in sliced:
            sliced[self.actions_key] = action
        return Served(action, sliced, query, index, self._recovering)

    def _check(self, method: str) -> None:
        if not self._started:
            raise StateError(f"ChunkBroker.{method}() called before reset(instruction)")

    def _step(self, answer: str | Plan | None, executed: list[list[float]] | None) -> Any:
        decision = None if self.monitor is None else self.monitor.step(answer, executed_actions=executed)
        self.rewinds += bool(getattr(decision, "rewind_started", False))
        return decision

    def _report(
        self, answer: Any, decision: Any, result: Any, planned: int, dropped: int, env_step: int | None
    ) -> None:
        given, query = self.instruction, self.queries
        self.decision = decision
        self.queries = query + 1
        if decision is not None:
            self.instruction = decision.instruction
        if self.on_query is not None:
            info = QueryInfo(
                self.episode_id,
                query,
                env_step,
                given,
                answer,
                decision,
                result,
                planned,
                dropped,
                self.env,
                self.task,
            )
            self.on_query(info)

    def __repr__(self) -> str:
        return (
            f"ChunkBroker(action_horizon={self.action_horizon}, episode={self.episode_id!r}, "
            f"queries={self.queries}, queued={len(self._queue)}, rewinds={self.rewinds})"
        )
