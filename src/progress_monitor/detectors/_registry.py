"""The detector registry: type name -> settings class (whose ``build()`` makes the detector).

A new detector is one file (the detector and its :class:`DetectorConfig` subclass) plus one line
in :data:`DETECTORS`; a detector of your own can be added at run time with
:func:`register_detector`. A :class:`~progress_monitor.MonitorConfig` lists detectors by these
names (``{"type": "progress_stall", ...}``), and ``progress-monitor replay|calibrate`` find them here.
"""

from __future__ import annotations

import inspect
from typing import Final

from progress_monitor.detectors._approach import ApproachStallConfig
from progress_monitor.detectors._confidence import CountConfidenceConfig
from progress_monitor.detectors._count_regression import CountRegressionConfig
from progress_monitor.detectors._debounced import DebouncedCountRegressionConfig
from progress_monitor.detectors._empty_grasp import EmptyGraspConfig
from progress_monitor.detectors._spec import DetectorConfig
from progress_monitor.detectors._stagnation import TrajectoryStagnationConfig
from progress_monitor.detectors._stall import ProgressStallConfig
from progress_monitor.detectors._time_budget import TimeBudgetConfig

__all__ = ["DETECTORS", "UnknownDetectorError", "detector_type", "register_detector"]

DETECTORS: Final[dict[str, type[DetectorConfig]]] = {
    "count_regression": CountRegressionConfig,
    "trajectory_stagnation": TrajectoryStagnationConfig,
    "progress_stall": ProgressStallConfig,
    "debounced_count_regression": DebouncedCountRegressionConfig,
    "count_confidence": CountConfidenceConfig,
    "time_budget": TimeBudgetConfig,
    "approach_stall": ApproachStallConfig,
    "empty_grasp": EmptyGraspConfig,
}
"""Type name -> settings class, in the order the docs and ``--help`` list them."""


class UnknownDetectorError(KeyError):
    """A detector type name that is not registered; the message lists the valid names."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0])


def detector_type(name: str) -> type[DetectorConfig]:
    """The settings class registered as ``name``.

    Raises:
        UnknownDetectorError: (a ``KeyError``) ``name`` is not registered; the message lists the
            valid names.

    Example:
        >>> detector_type("progress_stall").__name__
        'ProgressStallConfig'
        >>> try:
        ...     detector_type("stal")
        ... except KeyError as err:
        ...     print(err)
        unknown detector type 'stal'; valid names: approach_stall, count_confidence, ...
    """
    try:
        return DETECTORS[name]
    except (KeyError, TypeError):
        valid = ", ".join(sorted(DETECTORS))
        raise UnknownDetectorError(f"unknown detector type {name!r}; valid names: {valid}") from None


def register_detector(config_class: type[DetectorConfig], *, replace: bool = False) -> None:
    """Register a settings class under its ``type`` name (``replace=True`` to override one).

    Raises:
        TypeError: ``config_class`` is not a :class:`DetectorConfig` subclass with a ``type`` default
            and a ``build`` method.
        ValueError: the name is taken and ``replace`` is false.
    """
    if not (isinstance(config_class, type) and issubclass(config_class, DetectorConfig)):
        raise TypeError(f"a detector type must subclass DetectorConfig, actual value: {config_class!r}")
    if inspect.isabstract(config_class):
        raise TypeError(f"{config_class.__name__} must define build() (the detector its settings describe)")
    name = config_class.type_name()
    if not name or name == "None":
        raise TypeError(f"{config_class.__name__} must give its type field a default (its registry name)")
    if name in DETECTORS and DETECTORS[name] is not config_class and not replace:
        raise ValueError(f"detector type {name!r} is already registered (pass replace=True to override)")
    DETECTORS[name] = config_class
