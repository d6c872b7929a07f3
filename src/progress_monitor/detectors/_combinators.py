"""Combining detectors: :class:`AnyOf` fires when one child fires, :class:`AllOf` when all do."""

from __future__ import annotations

from typing import Any

from progress_monitor._errors import ConfigError, StateError
from progress_monitor._plan import Plan
from progress_monitor.detectors._base import Anomaly, Detector

__all__ = ["AllOf", "AnyOf"]


class _Combinator:
    __slots__ = ("detectors", "enabled", "name")

    def __init__(self, *detectors: Detector, name: str | None = None, enabled: bool = True) -> None:
        for i, detector in enumerate(detectors):
            if not isinstance(detector, Detector):
                raise ConfigError(
                    f"detectors[{i}]", detector, "must follow the Detector protocol (name, update, reset)"
                )
        names = [d.name for d in detectors]
        if len(set(names)) != len(names):
            raise ConfigError("detectors", names, "names must be unique within a combinator")
        self.detectors: tuple[Detector, ...] = tuple(detectors)
        self.enabled = bool(enabled)
        kind = type(self).__name__
        self.name = name if name is not None else f"{kind}({','.join(names)})"

    def _active(self) -> tuple[Detector, ...]:
        return tuple(d for d in self.detectors if getattr(d, "enabled", True))

    def _fired(self, step: int, plan: Plan | None) -> list[Anomaly]:
        # Every child sees every query, so all histories stay in step.
        fired = []
        for detector in self.detectors:
            anomaly = detector.update(step, plan)
            if anomaly is not None:
                fired.append(anomaly)
        return fired

    def reset(self) -> None:
        """Reset every child."""
        for detector in self.detectors:
            detector.reset()

    def state_dict(self) -> dict[str, Any]:
        """Every child's saved state, by name (children must have ``state_dict``)."""
        out: dict[str, Any] = {}
        for detector in self.detectors:
            save = getattr(detector, "state_dict", None)
            if save is None:
                raise StateError(f"detector {detector.name!r} has no state_dict(); it cannot be saved")
            out[detector.name] = save()
        return {"children": out}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore every child from :meth:`state_dict` output."""
        children = state.get("children") if isinstance(state, dict) else None
        if not isinstance(children, dict) or set(children) != {d.name for d in self.detectors}:
            raise StateError(f"{self.name}: saved state does not match detectors")
        for detector in self.detectors:
            load = getattr(detector, "load_state_dict", None)
            if load is None:
                raise StateError(f"detector {detector.name!r} has no load_state_dict()")
            load(children[detector.name])

    def __repr__(self) -> str:
        inner = ", ".join(repr(d) for d in self.detectors)
        return f"{type(self).__name__}({inner}, name={self.name!r})"


class AnyOf(_Combinator):
    """Fires when any enabled child fires; reports the first child (in order) that did.

    Example:
        >>> from progress_monitor import CountRegression, TrajectoryStagnation
        >>> det = AnyOf(CountRegression(), TrajectoryStagnation())
        >>> det.name
        'AnyOf(count_regression,trajectory_stagnation)'
    """

    __slots__ = ()

    def update(self, step: int, plan: Plan | None) -> Anomaly | None:
        """Update every child; return the first anomaly, if any."""
        if not self.enabled:
            return None
        first = None
        for detector in self.detectors:  # every child sees every query, so all histories stay in step
            anomaly = detector.update(step, plan)
            if first is None:
                first = anomaly
        return first


class AllOf(_Combinator):
    """Fires when every enabled child fires at the same query (never, if none is enabled).

    Example:
        >>> from progress_monitor import CountRegression, TrajectoryStagnation
        >>> det = AllOf(CountRegression(), TrajectoryStagnation(), name="both")
        >>> det.name
        'both'
    """

    __slots__ = ()

    def update(self, step: int, plan: Plan | None) -> Anomaly | None:
        """Update every child; return a joint anomaly when all enabled children fired."""
        if not self.enabled:
            return None
        active = self._active()
        fired = self._fired(step, plan)
        if not active or len(fired) < len(active):
            return None
        reason = "; ".join(f"{a.detector}: {a.reason}" for a in fired)
        return Anomaly(self.name, step, reason)
