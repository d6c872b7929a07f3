"""Trajectory stagnation: the planned trajectory not changing for a whole window of queries."""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

from pydantic import Field, field_validator

from progress_monitor._errors import ConfigError
from progress_monitor._plan import Plan, Point
from progress_monitor.detectors._base import Anomaly, MissingPolicy
from progress_monitor.detectors._spec import Axis, DetectorConfig
from progress_monitor.detectors._window import WindowDetector

__all__ = ["TrajectoryStagnation", "TrajectoryStagnationConfig", "trajectory_spread"]

Trajectory = tuple[Point, ...]


def trajectory_spread(trajectories: tuple[Trajectory, ...]) -> float:
    """The largest coordinate range over the trajectories, point by point (``inf`` if lengths differ).

    For each point index and each axis, take ``max - min`` over the trajectories; the spread is the
    largest of these. It is 0 exactly when all trajectories are identical, and it is at most ``t``
    exactly when every pair of trajectories differs by at most ``t`` pixels in every coordinate.
    """
    if not trajectories:
        return 0.0
    length = len(trajectories[0])
    if any(len(t) != length for t in trajectories):
        return math.inf
    spread = 0
    for points in zip(*trajectories, strict=True):
        xs = [p[0] for p in points]
        ys = [p[1] for p in points]
        spread = max(spread, max(xs) - min(xs), max(ys) - min(ys))
    return float(spread)


class TrajectoryStagnation(WindowDetector[Trajectory]):
    """Fires when the planned trajectory stays the same for all of the last ``window`` queries.

    "The same" means a :func:`trajectory_spread` of at most ``tolerance`` pixels: every pair of
    recorded trajectories has the same number of points and differs by at most ``tolerance`` in
    every coordinate. ``tolerance=0`` is exact equality, as in the paper; a pixel or two absorbs
    the numerical noise of different inference backends.

    Args:
        window: how many trajectories must agree (>= 2).
        tolerance: largest per-coordinate difference, in pixels, still counted as "unchanged".
        on_missing: what a query without a trajectory does (see :data:`MissingPolicy`).
        enabled: a disabled detector records nothing and never fires.
        name: the name reported in anomalies.

    Example:
        >>> from progress_monitor import Plan, Point
        >>> det = TrajectoryStagnation(window=3)
        >>> plan = Plan(trajectory=(Point(10, 10), Point(20, 30)))
        >>> [det.update(i, plan) is not None for i in range(3)]
        [False, False, True]
    """

    __slots__ = ("tolerance",)

    def __init__(
        self,
        window: int = 8,
        *,
        tolerance: float = 0.0,
        on_missing: MissingPolicy = "skip",
        enabled: bool = True,
        name: str = "trajectory_stagnation",
    ) -> None:
        super().__init__(window, on_missing=on_missing, enabled=enabled, name=name)
        if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float)):
            raise ConfigError("tolerance", tolerance, "must be a number >= 0")
        if not (math.isfinite(tolerance) and tolerance >= 0):
            raise ConfigError("tolerance", tolerance, "must be a finite number >= 0")
        self.tolerance = float(tolerance)

    def read(self, plan: Plan) -> Trajectory | None:
        """The plan's planned trajectory."""
        return plan.trajectory

    def judge(self, step: int) -> Anomaly | None:
        """A full window whose spread is within the tolerance."""
        history = self._history
        trajectories = history.values
        if len(trajectories) < self.window:  # the window (the history's capacity) is not full yet
            return None
        if self.tolerance == 0.0:
            if trajectories.count(trajectories[0]) != len(trajectories):  # not all equal to the first
                return None
            spread = 0.0
        else:
            spread = trajectory_spread(trajectories)
            if spread > self.tolerance:
                return None
        return Anomaly(
            self.name,
            step,
            f"planned trajectory unchanged for {self.window} queries "
            f"(steps {history[0].step}..{step}, spread {spread:g} px <= {self.tolerance:g} px)",
        )

    def encode(self, value: Trajectory) -> Any:
        """A trajectory as a list of ``[x, y]`` pairs."""
        return [list(p) for p in value]

    def decode(self, data: Any) -> Trajectory:
        """A saved trajectory."""
        return tuple(Point(int(x), int(y)) for x, y in data)

    def __repr__(self) -> str:
        return (
            f"TrajectoryStagnation(window={self.window}, tolerance={self.tolerance:g}, "
            f"on_missing={self.on_missing!r}, enabled={self.enabled}, name={self.name!r})"
        )


class TrajectoryStagnationConfig(DetectorConfig):
    """Settings of :class:`TrajectoryStagnation`.

    Example:
        >>> TrajectoryStagnationConfig(tolerance=2).build().tolerance
        2.0
    """

    type: Literal["trajectory_stagnation"] = "trajectory_stagnation"
    window: int = Field(8, ge=2, le=1000, description="trajectories that must agree")
    tolerance: float = Field(0.0, ge=0.0, description="pixels still counted as unchanged")
    on_missing: MissingPolicy = "skip"

    label: ClassVar[str] = "stagnation"
    calibration: ClassVar[dict[str, Axis]] = {
        "window": Axis((4, 6, 8, 10, 12, 16), "high"),
        "tolerance": Axis((0.0, 1.0, 2.0, 4.0, 8.0), "low"),
    }

    @field_validator("tolerance")
    @classmethod
    def _finite(cls, value: float) -> float:
        if not math.isfinite(value):
            raise ValueError("tolerance must be finite")
        return value

    def progress_bounds(self) -> dict[str, int]:
        """A trajectory moving by more than ``tolerance`` each query never fires."""
        return {"min_move": math.floor(self.tolerance) + 1}

    def build(self) -> TrajectoryStagnation:
        """The detector."""
        return TrajectoryStagnation(
            self.window,
            tolerance=self.tolerance,
            on_missing=self.on_missing,
            enabled=self.enabled,
            name=self.detector_name,
        )
