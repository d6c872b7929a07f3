"""``ProgressMonitorVectorWrapper``: one monitor per sub-environment of a gymnasium vector env.

Needs gymnasium (the ``gym`` extra: ``pip install -e ".[gym]"`` from a clone).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from progress_monitor._extras import install_hint

try:
    import gymnasium
    from gymnasium.vector import VectorWrapper
except ImportError:
    raise ImportError(f"ProgressMonitorVectorWrapper needs gymnasium: {install_hint('gym')}") from None

from progress_monitor._broker import ChunkBroker, QueryInfo
from progress_monitor._config import MonitorConfig
from progress_monitor._errors import StateError
from progress_monitor._monitor import Decision, ProgressMonitor
from progress_monitor.adapters._gym_wrapper import Answer, instruction_from, report

__all__ = ["ProgressMonitorVectorWrapper"]


class ProgressMonitorVectorWrapper(VectorWrapper):
    """Runs one :class:`ProgressMonitor` per sub-environment and reports them in ``info``.

    Answers come as one per sub-environment: :meth:`observe` with a list (``None`` where that
    environment's query failed; ``envs=`` to observe only some), or step with
    ``{"action": actions, "answer": answers}``. After every ``reset`` and ``step``,
    ``info[info_key]`` is a list with one report per sub-environment, as
    :class:`ProgressMonitorWrapper` writes for one. When a sub-environment terminates or is
    truncated, its monitor starts a new episode under the same instruction (gymnasium resets the
    sub-environment itself).

    Args:
        env: the vector environment.
        monitor: the first sub-environment's monitor (default: the ``paper`` preset); the others
            get fresh copies of it.
        instruction: the task instruction, one for all or one per sub-environment (else
            ``options["instruction"]`` at reset, else ``info["instruction"]``).
        info_key: where the reports go in ``info``.
        on_query: called with a :class:`~progress_monitor.QueryInfo` at every observed
            answer (``info.env`` is the sub-environment).

    Example:
        >>> import gymnasium
        >>> envs = gymnasium.make_vec("CartPole-v1", num_envs=2, vectorization_mode="sync")
        >>> env = ProgressMonitorVectorWrapper(envs, instruction="balance the pole")
        >>> _, info = env.reset(seed=0)
        >>> for count in (1, 2, 2):
        ...     _ = env.observe([f"The number of subtasks is {count}.", "The number of subtasks is 1."])
        ...     _, _, _, _, info = env.step([0, 0])
        >>> [r["instruction"] for r in info["progress_monitor"]]
        ['return to initial position', 'balance the pole']
    """

    def __init__(
        self,
        env: gymnasium.vector.VectorEnv,
        monitor: ProgressMonitor | None = None,
        *,
        instruction: str | Sequence[str] | None = None,
        info_key: str = "progress_monitor",
        on_query: Callable[[QueryInfo], None] | None = None,
    ) -> None:
        super().__init__(env)
        first = ProgressMonitor(MonitorConfig.preset("paper")) if monitor is None else monitor
        template = copy.deepcopy(first)
        n = self.num_envs
        self.monitors = [first, *(copy.deepcopy(template) for _ in range(n - 1))]
        self.brokers = [ChunkBroker(m, on_query=on_query, env=i) for i, m in enumerate(self.monitors)]
        self.instruction = instruction
        self.info_key = info_key
        self._fresh = [False] * n
        self._steps = [0] * n

    @property
    def decisions(self) -> tuple[Decision | None, ...]:
        """Every sub-environment's latest decision."""
        return tuple(b.decision for b in self.brokers)

    def _instructions(self, found: Any) -> list[str]:
        tasks = [found] * self.num_envs if isinstance(found, str) else [str(t) for t in found]
        if len(tasks) != self.num_envs:
            raise StateError(
                f"ProgressMonitorVectorWrapper: give one instruction or {self.num_envs}, "
                f"actual number: {len(tasks)}"
            )
        return tasks

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset every sub-environment and start every monitor's episode."""
        obs, info = self.env.reset(seed=seed, options=options)  # type: ignore[arg-type]
        found = instruction_from(self.instruction, options, info, "ProgressMonitorVectorWrapper")
        for broker, task in zip(self.brokers, self._instructions(found), strict=True):
            broker.reset(task)
        self._fresh = [False] * self.num_envs
        self._steps = [0] * self.num_envs
        return obs, {**info, self.info_key: self._reports()}

    def observe(
        self,
        answers: Sequence[Answer],
        *,
        envs: Sequence[int] | None = None,
        executed_actions: Sequence[Sequence[Sequence[float]] | None] | None = None,
    ) -> tuple[Decision, ...]:
        """Give the monitors of ``envs`` (default: all) one answer each; returns their decisions."""
        if not all(b.started for b in self.brokers):
            raise StateError("ProgressMonitorVectorWrapper.observe() called before reset()")
        chosen = list(range(self.num_envs)) if envs is None else list(envs)
        if isinstance(answers, (str, bytes)) or len(answers) != len(chosen):
            raise ValueError(
                f"observe() needs one answer per observed environment ({len(chosen)}), actual value: "
                f"{answers!r:.80}"
            )
        executed = [None] * len(chosen) if executed_actions is None else list(executed_actions)
        decisions = []
        for env, answer, done in zip(chosen, answers, executed, strict=True):
            decisions.append(
                self.brokers[env].observe(answer, executed_actions=done, env_step=self._steps[env])
            )
            self._fresh[env] = True
        return tuple(decisions)

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        """Step every sub-environment (observing ``actions["answer"]`` first if given that way)."""
        if isinstance(actions, Mapping) and set(actions) == {"action", "answer"}:
            self.observe(actions["answer"])
            actions = actions["action"]
        obs, rewards, terminations, truncations, info = self.env.step(actions)
        reports = self._reports()
        self._fresh = [False] * self.num_envs
        for env, broker in enumerate(self.brokers):
            self._steps[env] += 1
            if bool(terminations[env]) or bool(truncations[env]):
                broker.reset(broker.task)
                self._steps[env] = 0
        return obs, rewards, terminations, truncations, {**info, self.info_key: reports}

    def _reports(self) -> list[dict[str, Any]]:
        return [report(b, fresh) for b, fresh in zip(self.brokers, self._fresh, strict=True)]
