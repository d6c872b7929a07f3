"""The closed-loop runner: policy -> answer + action chunk -> monitor -> instruction -> policy.

``run_episode`` brokers the chunks with the core's :class:`progress_monitor.ChunkBroker` (the
same broker as ``MonitoredPolicy`` and ``MonitoredLeRobotPolicy``): it executes each chunk, hands
every answer and the actions actually executed since the last query to the monitor, passes the
monitor's instruction to the next query and drops the chunk when a rewind starts (the chunk the
triggering answer came with is never executed; the next query is made at once under the rewind
instruction). The last chunk of a rewind is executed; the task instruction returns at the query
after it. In reverse-replay mode the recovery actions are executed instead. Images are rendered
only on query steps. A policy's :class:`Plan` answer gets the robot's gripper opening at the
query attached (``Plan.gripper_opening``, which the ``empty_grasp`` detector reads); a text
answer goes to the monitor as it is.

The ``monitor`` is duck-typed: ``reset(instruction)`` and ``step(answer, *, executed_actions)``
returning a decision with ``instruction``, ``anomaly``, ``rewind_started`` and, optionally,
``recovery_actions``, ``plan`` and ``parse_error`` (:class:`progress_monitor.ProgressMonitor` fits).

Example:
    >>> env = make_env("lift")  # doctest: +SKIP
    >>> result = run_episode(env, ScriptedExpert(env), max_steps=150)  # doctest: +SKIP
    >>> result.success  # doctest: +SKIP
    True
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from progress_monitor import MAX_OPENING, MIN_OPENING, ChunkBroker, Plan, Point, QueryInfo

if TYPE_CHECKING:
    from spr_reference.conditions.faults import FaultSpec
    from spr_reference.sim.env import Observation, SimEnv

__all__ = ["EpisodeResult", "Monitor", "Policy", "QueryTrace", "StepHook", "run_episode"]


@runtime_checkable
class Policy(Protocol):
    """Any callable from (observation, instruction) to an answer and an action chunk.

    It may return a :class:`~spr_reference.expert.scripted.PolicyOutput` or an ``(answer, actions)``
    pair, where ``answer`` is text or a :class:`Plan` and ``actions`` has shape ``(k, 7)``.
    A ``reset()`` method, if present, is called at the start of each episode.
    """

    def __call__(self, observation: Observation, instruction: str) -> Any: ...


@runtime_checkable
class Monitor(Protocol):
    """The monitor interface the runner uses (``progress_monitor.ProgressMonitor`` fits)."""

    def reset(self, instruction: str) -> None: ...

    def step(self, answer: Any, *, executed_actions: Sequence[Sequence[float]] | None = None) -> Any: ...


class StepHook(Protocol):
    """Called by the runner after the reset (``step`` is ``None``) and after every control step."""

    def __call__(self, env: SimEnv, observation: Observation, action: NDArray[np.float64] | None) -> None: ...


@dataclass(frozen=True, slots=True)
class QueryTrace:
    """One model query of an episode.

    Attributes:
        step: control step at which the query was made.
        instruction: the instruction the policy was given.
        answer: the raw answer (text or plan) the monitor was given.
        plan: the plan the monitor read (``Decision.plan``; without a monitor, the answer read as a
            default monitor reads it); ``None`` when it could not be read.
        parse_error: why the answer could not be (fully) read, else ``None``.
        decision: the monitor's decision, or ``None`` without a monitor.
        true_grip_pixel: the grip site on the 256 grid at the query (``None`` when off-screen).
        executed: how many actions of this query's chunk (or recovery) were executed.
        dropped: how many were dropped (a rewind started, or the episode ended).
        text: the model's own answer text (``output.text``, or the answer when it is text), if any.
    """

    step: int
    instruction: str
    answer: Plan | str
    plan: Plan | None
    parse_error: str | None
    decision: Any
    true_grip_pixel: Point | None
    executed: int = 0
    dropped: int = 0
    text: str | None = None


@dataclass(frozen=True, slots=True)
class EpisodeResult:
    """The outcome of :func:`run_episode`.

    Attributes:
        success: the benchmark's success check passed.
        steps: control steps executed.
        success_step: the first step at which the check passed (``None`` if never).
        queries: the per-query log.
        rewinds: how many rewinds started (``Decision.rewind_started``; a reverse replay counts).
        anomalies: ``(query index, step, anomaly)`` for each query whose decision had one.
        faults: names of the faults that fired, with their step.
        wall_time: seconds spent in the episode; ``policy_time``: of those, inside the policy.
    """

    success: bool
    steps: int
    success_step: int | None
    queries: tuple[QueryTrace, ...]
    rewinds: int
    anomalies: tuple[tuple[int, int, Any], ...]
    faults: tuple[tuple[str, int], ...] = ()
    wall_time: float = 0.0
    policy_time: float = 0.0
    extras: dict[str, Any] = field(default_factory=dict)


def _split(output: Any) -> tuple[Plan | str, NDArray[np.float64], str | None]:
    if hasattr(output, "answer") and hasattr(output, "actions"):
        answer, actions = output.answer, output.actions
    elif isinstance(output, tuple) and len(output) == 2:
        answer, actions = output
    else:
        raise TypeError(
            f"a policy must return PolicyOutput or (answer, actions), actual value: {type(output).__name__}"
        )
    if not isinstance(answer, (str, Plan)):
        raise TypeError(f"a policy answer must be str or Plan, actual type: {type(answer).__name__}")
    chunk = np.asarray(actions, dtype=np.float64)
    if chunk.ndim == 1:
        chunk = chunk[None]
    if chunk.ndim != 2 or chunk.shape[1] != 7:
        raise ValueError(f"a policy action chunk must have shape (k, 7), actual shape: {chunk.shape}")
    text = getattr(output, "text", None)
    return answer, chunk, text if isinstance(text, str) else (answer if isinstance(answer, str) else None)


def _opening(obs: Observation) -> float | None:
    """The observation's gripper opening when it is a distance a plan accepts, else ``None``."""
    opening = obs.gripper_opening
    return opening if MIN_OPENING <= opening <= MAX_OPENING else None


def _read(answer: Plan | str, decision: Any) -> tuple[Plan | None, str | None]:
    """The monitor's own reading of the answer, or (without one) a default monitor's."""
    if decision is not None and hasattr(decision, "plan"):
        return decision.plan, getattr(decision, "parse_error", None)
    if isinstance(answer, Plan):
        return answer, None
    from progress_monitor import parse_for_monitor

    return parse_for_monitor(answer)


def run_episode(
    env: SimEnv,
    policy: Policy | Callable[[Observation, str], Any],
    monitor: Monitor | None = None,
    *,
    max_steps: int | None = None,
    init_state: int | NDArray[np.float64] | None = 0,
    reset: bool = True,
    render: bool = True,
    instruction: str | None = None,
    execute: int | None = None,
    faults: Sequence[FaultSpec] = (),
    seed: int = 0,
    stop_on_success: bool = True,
    hooks: Sequence[StepHook] = (),
    on_query: Callable[[QueryInfo], None] | None = None,
) -> EpisodeResult:
    """Run one closed-loop episode.

    Args:
        env: the harness environment.
        policy: ``policy(observation, instruction)`` -> answer (text or plan) and action chunk.
        monitor: optional progress monitor (see the module docstring).
        max_steps: control-step limit (default: the task's usual limit).
        init_state: the initial state index (or a flat state) used when ``reset``.
        reset: reset ``env`` (and the policy's ``reset()``) first; ``False`` continues as is.
        render: render the policy image on query steps (``False`` for privileged experts).
        instruction: the task instruction (default: ``env.instruction``).
        execute: how many actions of each chunk to execute before the next query (default: all).
        faults: faults to inject (see :mod:`spr_reference.conditions.faults`).
        seed: seeds the faults' random generator.
        stop_on_success: end the episode as soon as the success check passes.
        hooks: called after the reset and after each step (recording).
        on_query: called with a :class:`progress_monitor.QueryInfo` after every model query, as
            the adapters call it (``RolloutLogWriter.log_query`` fits).
    """
    from spr_reference.conditions.faults import FaultSet

    limit = env.task.max_steps if max_steps is None else max_steps
    if limit < 0:
        raise ValueError(f"max_steps must be >= 0, actual value: {limit}")
    if execute is not None and execute < 1:
        raise ValueError(f"execute must be >= 1, actual value: {execute}")
    start = time.perf_counter()
    if reset:
        obs = env.reset(init_state, render=render)
        if hasattr(policy, "reset"):
            policy.reset()
    else:
        obs = env.observe(render=render)
    task_instruction = env.instruction if instruction is None else instruction
    broker = ChunkBroker(monitor, action_horizon=execute, on_query=on_query)
    broker.reset(task_instruction)
    active = FaultSet(faults, env, seed)
    for hook in hooks:
        hook(env, obs, None)
    queries: list[QueryTrace] = []
    counts: list[list[int]] = []  # per query: [executed, dropped]
    anomalies: list[tuple[int, int, Any]] = []
    policy_time = 0.0
    success_step: int | None = None
    while env.step_count < limit:
        while broker.needs_query:
            if obs.image is None and render:
                obs = env.observe(render=True)
            given = broker.instruction
            t0 = time.perf_counter()
            answer, chunk, text = _split(policy(obs, given))
            policy_time += time.perf_counter() - t0
            if isinstance(answer, Plan):
                answer = replace(answer, gripper_opening=_opening(obs))
            decision = broker.receive(answer, list(chunk))
            plan, error = _read(answer, decision)
            if getattr(decision, "anomaly", None) is not None:
                anomalies.append((len(queries), obs.step, decision.anomaly))
            queries.append(
                QueryTrace(obs.step, given, answer, plan, error, decision, obs.grip_pixel.grid, text=text)
            )
            dropped = 0 if broker.queued_actions else len(chunk[:execute])
            counts.append([0, dropped])
        served = broker.next()
        counts[served.query][0] += 1
        action = active.filter_action(served.action, env.step_count)
        obs = env.step(action, render=render and broker.needs_query)
        if active.after_step(env.step_count):
            obs = env.observe(render=render and broker.needs_query)
        for hook in hooks:
            hook(env, obs, action)
        if success_step is None and env.check_success():
            success_step = env.step_count
            if stop_on_success:
                break
    if counts:
        counts[-1][1] += broker.drop_queued_actions()
    records = tuple(replace(q, executed=e, dropped=d) for q, (e, d) in zip(queries, counts, strict=True))
    return EpisodeResult(
        success=success_step is not None,
        steps=env.step_count,
        success_step=success_step,
        queries=records,
        rewinds=broker.rewinds,
        anomalies=tuple(anomalies),
        faults=active.fired,
        wall_time=time.perf_counter() - start,
        policy_time=policy_time,
    )
