"""``ProgressMonitor``: reads each model answer, detects lost progress, schedules the rewind."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, Literal, NamedTuple

from progress_monitor._actions import ActionDecoder
from progress_monitor._config import MonitorConfig
from progress_monitor._errors import ConfigError, StateError
from progress_monitor._parser import parse_for_monitor
from progress_monitor._plan import Plan
from progress_monitor._recovery import ReverseReplay
from progress_monitor._rewind import ReturnHome, RewindScheduler
from progress_monitor.detectors import AllOf, Anomaly, AnyOf, Detector

__all__ = ["Decision", "ProgressMonitor", "build_detector"]

_STATE_VERSION = 1


class Decision(NamedTuple):
    """What the monitor decided after one model query.

    Attributes:
        step: index of the query (0-based, counted from ``reset``).
        instruction: the instruction to give the model at the next query.
        rewinding: whether the rewind instruction is in force for the next query.
        anomaly: what fired at this query, or ``None``.
        rewind_started: a rewind (or a reverse replay) started at this query.
        rewind_ended: the rewind in force ended at this query; the original instruction is back.
        rewind_remaining: queries left under the rewind instruction after this one.
        suppressed: why a fired anomaly started no rewind (``"cooldown"``, ``"max_rewinds"``,
            ``"disabled"``), else ``None``.
        subtask_count: the remaining-subtask count read at this query, if any.
        parse_error: why the answer could not be (fully) read or used, else ``None``.
        recovery_actions: with ``rewind.mode="reverse_replay"``, the actions to execute now.
        plan: the plan the monitor read from the answer (``None`` when it could not read one), so
            that a loop or a log needs no second parse.
    """

    step: int
    instruction: str
    rewinding: bool
    anomaly: Anomaly | None = None
    rewind_started: bool = False
    rewind_ended: bool = False
    rewind_remaining: int = 0
    suppressed: str | None = None
    subtask_count: int | None = None
    parse_error: str | None = None
    recovery_actions: tuple[tuple[float, ...], ...] | None = None
    plan: Plan | None = None

    @property
    def mode(self) -> Literal["normal", "rewind"]:
        """``"rewind"`` while the rewind instruction is in force, else ``"normal"``."""
        return "rewind" if self.rewinding else "normal"

    @property
    def drop_queued_actions(self) -> bool:
        """Whether queued actions must be dropped now: the instruction changed, or a replay began."""
        return self.rewind_started or self.rewind_ended

    def to_event(self) -> dict[str, Any]:
        """The decision as a plain, JSON-ready dict."""
        return {
            "step": self.step,
            "instruction": self.instruction,
            "mode": self.mode,
            "rewinding": self.rewinding,
            "subtask_count": self.subtask_count,
            "anomaly": None if self.anomaly is None else self.anomaly.to_dict(),
            "rewind_started": self.rewind_started,
            "rewind_ended": self.rewind_ended,
            "rewind_remaining": self.rewind_remaining,
            "suppressed": self.suppressed,
            "parse_error": self.parse_error,
            "recovery_actions": None
            if self.recovery_actions is None
            else [list(a) for a in self.recovery_actions],
            "plan": None if self.plan is None else self.plan.to_dict(),
        }

    @classmethod
    def from_event(cls, event: dict[str, Any]) -> Decision:
        """Rebuild a decision from :meth:`to_event` output."""
        anomaly = event.get("anomaly")
        actions = event.get("recovery_actions")
        plan = event.get("plan")
        return cls(
            step=int(event["step"]),
            instruction=str(event["instruction"]),
            rewinding=bool(event["rewinding"]),
            anomaly=None if anomaly is None else Anomaly(**anomaly),
            rewind_started=bool(event["rewind_started"]),
            rewind_ended=bool(event["rewind_ended"]),
            rewind_remaining=int(event["rewind_remaining"]),
            suppressed=event.get("suppressed"),
            subtask_count=event.get("subtask_count"),
            parse_error=event.get("parse_error"),
            recovery_actions=None if actions is None else tuple(tuple(map(float, a)) for a in actions),
            plan=None if plan is None else Plan.from_dict(plan),
        )


class _Watch(NamedTuple):
    """What watching one normal query gave: the anomaly, and whether it started a recovery."""

    anomaly: Anomaly | None = None
    started: bool = False
    suppressed: str | None = None
    recovery: tuple[tuple[float, ...], ...] | None = None


def build_detector(config: MonitorConfig) -> AnyOf | AllOf:
    """The detector a config describes: each of ``config.detectors`` built, combined by ``combine``."""
    children = tuple(entry.build() for entry in config.detectors)
    return AnyOf(*children, name="any") if config.combine == "any" else AllOf(*children, name="all")


class ProgressMonitor:
    """Watches a progress-aware policy's answers and rewinds it when progress is lost.

    Call :meth:`reset` with the task instruction at the start of each episode, then :meth:`step`
    once per model query with the model's answer (text is parsed; a :class:`Plan` is used as is).
    Give the model :attr:`Decision.instruction` at the next query.

    Args:
        config: the settings (default: :class:`MonitorConfig` defaults, which equal the ``paper`` preset).
        detector: a detector to use instead of the one ``config`` describes.
        action_decoder: decodes action *tokens* in answers (see :class:`ActionDecoder`).

    Example:
        >>> monitor = ProgressMonitor(MonitorConfig.preset("paper"))
        >>> monitor.reset("put the bowl on the plate")
        >>> for count in [1, 2, 2]:
        ...     d = monitor.step(Plan(count=count))
        >>> d.anomaly.detector, d.instruction, d.rewinding
        ('count_regression', 'return to initial position', True)
    """

    def __init__(
        self,
        config: MonitorConfig | None = None,
        *,
        detector: Detector | None = None,
        action_decoder: ActionDecoder | None = None,
    ) -> None:
        self.config = MonitorConfig() if config is None else config
        if not isinstance(self.config, MonitorConfig):
            raise TypeError(f"config must be a MonitorConfig, actual type: {type(config).__name__}")
        self.detector: Detector = build_detector(self.config) if detector is None else detector
        self.action_decoder = action_decoder
        r = self.config.rewind
        self.scheduler = RewindScheduler(
            r.instruction, steps=r.steps, cooldown=r.cooldown, max_rewinds=r.max_rewinds
        )
        self.replay = (
            ReverseReplay(r.replay_horizon, gripper=r.replay_gripper) if r.mode == "reverse_replay" else None
        )
        self.home = ReturnHome(r.home_radius) if r.until == "home" else None
        self._strict = self.config.parse == "strict"
        self._started = False
        self._step = 0
        self._decisions: list[Decision] = []

    @classmethod
    def from_preset(cls, name: str, **kwargs: Any) -> ProgressMonitor:
        """Deprecated: use ``ProgressMonitor(MonitorConfig.preset(name), **kwargs)``."""
        warnings.warn(
            "ProgressMonitor.from_preset(name) is deprecated; "
            "use ProgressMonitor(MonitorConfig.preset(name))",
            DeprecationWarning,
            stacklevel=2,
        )
        return cls(MonitorConfig.preset(name), **kwargs)

    def reset(self, instruction: str) -> None:
        """Start an episode with ``instruction``; clears every history, rewind and event."""
        self.scheduler.reset(instruction)
        self.detector.reset()
        if self.replay is not None:
            self.replay.reset()
        if self.home is not None:
            self.home.reset()
        self._started = True
        self._step = 0
        self._decisions = []

    @property
    def instruction(self) -> str:
        """The instruction for the next model query."""
        return self.scheduler.instruction

    @property
    def rewinding(self) -> bool:
        """Whether the rewind instruction is in force."""
        return self.scheduler.active

    def _read(self, answer: str | Plan | None) -> tuple[Plan | None, str | None]:
        if isinstance(answer, Plan):
            return answer, None
        if answer is None:
            return None, "no answer"
        if not isinstance(answer, str):
            raise TypeError(f"answer must be a str, a Plan or None, actual type: {type(answer).__name__}")
        return parse_for_monitor(answer, strict=self._strict, action_decoder=self.action_decoder)

    def step(
        self,
        answer: str | Plan | None,
        *,
        executed_actions: Sequence[Sequence[float]] | None = None,
    ) -> Decision:
        """Take one model answer and decide the next instruction.

        Args:
            answer: the model's text, a parsed :class:`Plan`, or ``None`` when the query failed.
                A bad answer never raises: it is a step without a reading (see ``on_missing``).
            executed_actions: for ``reverse_replay``, the actions actually executed since the
                last query (default: the answer's action chunk).

        A step is atomic: it returns a decision and advances the monitor, or raises and changes
        nothing. Actions ``reverse_replay`` cannot record (too narrow, not finite) are left out and
        reported in :attr:`Decision.parse_error`, like a flawed answer.

        Raises:
            StateError: before :meth:`reset`.
            TypeError: ``answer`` is of another type.
        """
        if not self._started:
            raise StateError("ProgressMonitor.step() called before reset(instruction)")
        plan, error = (answer, None) if type(answer) is Plan else self._read(answer)
        scheduler = self.scheduler
        replay = self.replay
        executed: tuple[tuple[float, ...], ...] = ()
        if replay is not None and not scheduler.active:
            given = executed_actions if executed_actions is not None else (plan.actions if plan else None)
            try:
                executed = () if given is None else replay.checked(given)
            except ConfigError as err:
                what = "executed_actions" if executed_actions is not None else "the answer's actions"
                problem = f"reverse_replay did not record {what}: {err}"
                error = problem if error is None else f"{error}; {problem}"
        # Nothing above changed any state; from here on nothing raises (a custom detector aside,
        # which raises before the step counter moves).
        step = self._step
        if scheduler.active:
            # An answer given under the rewind instruction is not recorded; with until="home" it
            # ends the rewind once its trajectory starts back home.
            home = self.home
            ended = scheduler.stop() if home is not None and home.reached(plan) else scheduler.advance()
            outcome = _Watch()
        else:
            if self.home is not None:
                self.home.observe(plan)
            ended = False
            outcome = self._watch(step, plan, executed)
        self._step = step + 1
        decision = Decision(
            step=step,
            instruction=scheduler.instruction,
            rewinding=scheduler.active,
            anomaly=outcome.anomaly,
            rewind_started=outcome.started,
            rewind_ended=ended,
            rewind_remaining=scheduler.remaining,
            suppressed=outcome.suppressed,
            subtask_count=None if plan is None else plan.count,
            parse_error=error,
            recovery_actions=outcome.recovery,
            plan=plan,
        )
        self._decisions.append(decision)
        return decision

    def _watch(self, step: int, plan: Plan | None, executed: tuple[tuple[float, ...], ...]) -> _Watch:
        """Record a normal query's reading; on an anomaly start the recovery, unless it is blocked."""
        scheduler, replay = self.scheduler, self.replay
        anomaly = self.detector.update(step, plan)
        if replay is not None:
            replay.record(executed)
        if anomaly is None:
            scheduler.advance()
            return _Watch()
        suppressed = "disabled" if not self.config.rewind.enabled else scheduler.blocked_by()
        if suppressed is not None:
            scheduler.advance()
            return _Watch(anomaly, suppressed=suppressed)
        self.detector.reset()
        if replay is None:
            scheduler.start()
            return _Watch(anomaly, started=True)
        recovery = replay.recovery_actions()
        replay.reset()
        scheduler.start_replay()
        return _Watch(anomaly, started=True, recovery=recovery)

    @property
    def decisions(self) -> tuple[Decision, ...]:
        """Every decision of the episode, in order."""
        return tuple(self._decisions)

    @property
    def events(self) -> list[dict[str, Any]]:
        """Every decision of the episode as a plain dict (for logs and offline replay)."""
        return [d.to_event() for d in self._decisions]

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume this episode with identical decisions, as plain data."""
        save = getattr(self.detector, "state_dict", None)
        if save is None:
            raise StateError(
                f"detector {self.detector.name!r} has no state_dict(); the monitor cannot be saved"
            )
        return {
            "version": _STATE_VERSION,
            "config": self.config.model_dump(mode="json"),
            "started": self._started,
            "step": self._step,
            "scheduler": self.scheduler.state_dict(),
            "detector": save(),
            "replay": None if self.replay is None else self.replay.state_dict(),
            "home": None if self.home is None else self.home.state_dict(),
            "events": self.events,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Resume from :meth:`state_dict` output; the saved config must equal this monitor's."""
        if not isinstance(state, dict) or state.get("version") != _STATE_VERSION:
            raise StateError(f"not a ProgressMonitor state (version {_STATE_VERSION} expected)")
        if MonitorConfig.model_validate(state.get("config")) != self.config:
            raise StateError("the saved state was made with a different MonitorConfig")
        load = getattr(self.detector, "load_state_dict", None)
        if load is None:
            raise StateError(f"detector {self.detector.name!r} has no load_state_dict()")
        try:
            decisions = [Decision.from_event(e) for e in state["events"]]
            step = int(state["step"])
            started = bool(state["started"])
        except (KeyError, TypeError, ValueError) as err:
            raise StateError(f"ProgressMonitor: bad saved state: {err!r}") from None
        home = None
        if self.home is not None:  # read first: a bad saved point changes nothing
            home = ReturnHome(self.home.radius)
            home.load_state_dict(state.get("home") or {"home": None})
        self.scheduler.load_state_dict(state["scheduler"])
        load(state["detector"])
        if self.replay is not None:
            self.replay.load_state_dict(state.get("replay") or {"actions": []})
        if home is not None:
            self.home = home
        self._decisions, self._step, self._started = decisions, step, started

    def __repr__(self) -> str:
        return f"ProgressMonitor(detector={self.detector!r}, scheduler={self.scheduler!r})"
