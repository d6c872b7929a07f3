"""Gymnasium wrappers that put the monitor's decision in ``info``: one env, or a vector env.

Needs gymnasium (the ``gym`` extra: ``pip install -e ".[gym]"`` from a clone); importing this module
without it raises an ``ImportError`` that says so.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, SupportsFloat

from progress_monitor._extras import install_hint

try:
    import gymnasium
except ImportError:
    raise ImportError(f"ProgressMonitorWrapper needs gymnasium: {install_hint('gym')}") from None

from progress_monitor._broker import ChunkBroker, QueryInfo
from progress_monitor._config import MonitorConfig
from progress_monitor._errors import StateError
from progress_monitor._monitor import Decision, ProgressMonitor
from progress_monitor._plan import Plan

__all__ = ["ProgressMonitorWrapper", "report"]

Answer = str | Plan | None


def report(broker: ChunkBroker, fresh: bool) -> dict[str, Any]:
    """What the wrappers put in ``info[info_key]`` for one environment."""
    decision = broker.decision
    return {
        "instruction": broker.instruction,
        "rewinding": bool(decision is not None and decision.rewinding),
        "drop_queued_actions": bool(fresh and decision is not None and decision.drop_queued_actions),
        "rewind_started": bool(fresh and decision is not None and decision.rewind_started),
        "decision": None if decision is None else decision.to_event(),
    }


def instruction_from(
    env_instruction: Any, options: Mapping[str, Any] | None, info: Mapping[str, Any], owner: str
) -> Any:
    """The task instruction(s) at reset: ``options["instruction"]``, the wrapper's, or ``info``'s."""
    found = (options or {}).get("instruction", env_instruction)
    if found is None:
        found = info.get("instruction")
    if found is None:
        raise StateError(
            f"{owner} needs the task instruction: pass instruction=..., "
            "reset(options={'instruction': ...}) or return info['instruction'] from the environment"
        )
    return found


class ProgressMonitorWrapper(gymnasium.Wrapper[Any, Any, Any, Any]):
    """Runs a :class:`ProgressMonitor` beside an environment and reports it in ``info``.

    The policy's answer reaches the monitor in either of two ways: call :meth:`observe` with it once
    per model query, or step with ``{"action": action, "answer": answer}`` (the answer is observed,
    then ``action`` is stepped). After every ``reset`` and ``step``, ``info[info_key]`` holds::

        {"instruction": ..., "rewinding": ..., "drop_queued_actions": ..., "rewind_started": ...,
         "decision": {...} | None}

    ``instruction`` is what the model must be given at its next query; ``drop_queued_actions`` and
    ``rewind_started`` are true on the first step after the decision that said so; ``decision`` is
    the latest :meth:`Decision.to_event`. For a vector environment use
    :class:`~progress_monitor.adapters.ProgressMonitorVectorWrapper`.

    Args:
        env: the environment.
        monitor: the monitor (default: ``ProgressMonitor(MonitorConfig.preset("paper"))``).
        instruction: the task instruction (else ``options["instruction"]`` at reset, else
            ``info["instruction"]`` from the environment's reset).
        info_key: where the report goes in ``info``.
        on_query: called with a :class:`~progress_monitor.QueryInfo` at every observed
            answer (episode id, query index, env step: steps since the reset).

    Example:
        >>> import gymnasium
        >>> env = ProgressMonitorWrapper(gymnasium.make("CartPole-v1"), instruction="balance the pole")
        >>> _, info = env.reset(seed=0)
        >>> for count in (1, 2, 2):
        ...     _ = env.observe(f"The number of subtasks is {count}.")
        ...     _, _, _, _, info = env.step(0)
        >>> info["progress_monitor"]["instruction"], info["progress_monitor"]["drop_queued_actions"]
        ('return to initial position', True)
    """

    def __init__(
        self,
        env: gymnasium.Env[Any, Any],
        monitor: ProgressMonitor | None = None,
        *,
        instruction: str | None = None,
        info_key: str = "progress_monitor",
        on_query: Callable[[QueryInfo], None] | None = None,
    ) -> None:
        super().__init__(env)
        self.monitor = ProgressMonitor(MonitorConfig.preset("paper")) if monitor is None else monitor
        self.instruction = instruction
        self.info_key = info_key
        self.broker = ChunkBroker(self.monitor, on_query=on_query)
        self._fresh = False
        self._steps = 0

    @property
    def decision(self) -> Decision | None:
        """The latest decision (``None`` before the first observed answer of an episode)."""
        return self.broker.decision  # type: ignore[no-any-return]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the environment and start the monitor's episode."""
        obs, info = self.env.reset(seed=seed, options=options)
        instruction = instruction_from(self.instruction, options, info, "ProgressMonitorWrapper")
        if not isinstance(instruction, str):
            raise StateError(
                f"ProgressMonitorWrapper: the instruction must be a str, actual value: {instruction!r}"
            )
        self.broker.reset(instruction)
        self._fresh, self._steps = False, 0
        return obs, {**info, self.info_key: report(self.broker, False)}

    def observe(
        self, answer: Answer, *, executed_actions: Sequence[Sequence[float]] | None = None
    ) -> Decision:
        """Give the monitor one model answer; returns its decision (also reported at the next step)."""
        if not self.broker.started:
            raise StateError("ProgressMonitorWrapper.observe() called before reset()")
        decision: Decision = self.broker.observe(
            answer, executed_actions=executed_actions, env_step=self._steps
        )
        self._fresh = True
        return decision

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the environment (observing ``action["answer"]`` first if given that way)."""
        if isinstance(action, Mapping) and set(action) == {"action", "answer"}:
            self.observe(action["answer"])
            action = action["action"]
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._steps += 1
        out = report(self.broker, self._fresh)
        self._fresh = False
        return obs, reward, terminated, truncated, {**info, self.info_key: out}
