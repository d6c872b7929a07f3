"""``ProgressMonitorWrapper``: a gymnasium wrapper that puts the monitor's decision in ``info``.

Needs gymnasium (the ``gym`` extra: ``pip install -e ".[gym]"`` from a clone); importing this module
without it raises an ``ImportError`` that says so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, SupportsFloat

from progress_monitor._extras import install_hint

try:
    import gymnasium
except ImportError:
    raise ImportError(f"ProgressMonitorWrapper needs gymnasium: {install_hint('gym')}") from None

from progress_monitor.errors import StateError
from progress_monitor.monitor import Decision, ProgressMonitor
from progress_monitor.plan import Plan

__all__ = ["ProgressMonitorWrapper"]


class ProgressMonitorWrapper(gymnasium.Wrapper[Any, Any, Any, Any]):
    """Runs a :class:`ProgressMonitor` beside an environment and reports it in ``info``.

    The policy's answer reaches the monitor in either of two ways: call :meth:`observe` with it once
    per model query, or step with ``{"action": action, "answer": answer}`` (the answer is observed,
    then ``action`` is stepped). After every ``reset`` and ``step``, ``info[info_key]`` holds::

        {"instruction": ..., "rewinding": ..., "drop_queued_actions": ..., "decision": {...} | None}

    ``instruction`` is what the model must be given at its next query; ``drop_queued_actions`` is
    true on the first step after a decision that changed the instruction; ``decision`` is the latest
    :meth:`Decision.to_event`.

    Args:
        env: the environment.
        monitor: the monitor (default: ``ProgressMonitor.from_preset("paper")``).
        instruction: the task instruction (else ``options["instruction"]`` at reset, else
            ``info["instruction"]`` from the environment's reset).
        info_key: where the report goes in ``info``.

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
    ) -> None:
        super().__init__(env)
        self.monitor = ProgressMonitor.from_preset("paper") if monitor is None else monitor
        self.instruction = instruction
        self.info_key = info_key
        self.decision: Decision | None = None
        self._fresh = False
        self._started = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the environment and start the monitor's episode."""
        obs, info = self.env.reset(seed=seed, options=options)
        instruction = (options or {}).get("instruction", self.instruction) or info.get("instruction")
        if not isinstance(instruction, str):
            raise StateError(
                "ProgressMonitorWrapper needs the task instruction: pass instruction=..., "
                "reset(options={'instruction': ...}) or return info['instruction'] from the environment"
            )
        self.monitor.reset(instruction)
        self.decision, self._fresh, self._started = None, False, True
        return obs, {**info, self.info_key: self._report()}

    def observe(
        self, answer: str | Plan | None, *, executed_actions: Sequence[Sequence[float]] | None = None
    ) -> Decision:
        """Give the monitor one model answer; returns its decision (also reported at the next step)."""
        if not self._started:
            raise StateError("ProgressMonitorWrapper.observe() called before reset()")
        self.decision = self.monitor.step(answer, executed_actions=executed_actions)
        self._fresh = True
        return self.decision

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the environment (observing ``action["answer"]`` first if given that way)."""
        if isinstance(action, Mapping) and set(action) == {"action", "answer"}:
            self.observe(action["answer"])
            action = action["action"]
        obs, reward, terminated, truncated, info = self.env.step(action)
        report = self._report()
        self._fresh = False
        return obs, reward, terminated, truncated, {**info, self.info_key: report}

    def _report(self) -> dict[str, Any]:
        decision = self.decision
        return {
            "instruction": self.monitor.instruction,
            "rewinding": self.monitor.rewinding,
            "drop_queued_actions": bool(
                self._fresh and decision is not None and decision.drop_queued_actions
            ),
            "decision": None if decision is None else decision.to_event(),
        }
