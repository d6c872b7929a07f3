"""``CalibrationGrid``: the parameter values calibration searches, per detector."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from progress_monitor._errors import ConfigError
from progress_monitor.detectors._spec import DetectorConfig

__all__ = ["CalibrationGrid"]

_LEGACY_GRID = {
    "count_windows": ("count_regression", "window", 2),
    "count_confirms": ("count_regression", "confirm", 1),
    "stagnation_windows": ("trajectory_stagnation", "window", 2),
    "stagnation_tolerances": ("trajectory_stagnation", "tolerance", 0),
}


def _values(name: str, values: Sequence[Any], minimum: float) -> tuple[Any, ...]:
    out = tuple(values)
    if not out:
        raise ConfigError(name, values, "must hold at least one value")
    for value in out:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < minimum:
            raise ConfigError(name, values, f"every value must be a number >= {minimum:g}")
    return out


@dataclass(frozen=True, slots=True)
class CalibrationGrid:
    """The parameter values searched, per detector; each detector's own defaults otherwise.

    ``values`` maps a detector (its name, else its type) to ``parameter -> values``. The four
    keyword fields are shortcuts for the count-regression and trajectory-stagnation parameters.

    Example:
        >>> from progress_monitor import MonitorConfig
        >>> from progress_monitor.offline import build_chains
        >>> grid = CalibrationGrid({"trajectory_stagnation": {"window": (6, 8), "tolerance": (0, 2)}})
        >>> (chain,) = build_chains(grid, MonitorConfig())["trajectory_stagnation"]
        >>> [(c.window, c.tolerance) for c in chain]
        [(8, 0.0), (6, 0.0), (6, 2.0)]
    """

    values: Mapping[str, Mapping[str, tuple[Any, ...]]] = field(default_factory=dict)
    count_windows: tuple[int, ...] | None = None
    count_confirms: tuple[int, ...] | None = None
    stagnation_windows: tuple[int, ...] | None = None
    stagnation_tolerances: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        values = {k: dict(v) for k, v in self.values.items()}
        for name, (detector, parameter, minimum) in _LEGACY_GRID.items():
            given = getattr(self, name)
            if given is not None:
                checked = _values(name, given, minimum)
                object.__setattr__(self, name, checked)
                values.setdefault(detector, {})[parameter] = checked
        for detector, params in values.items():
            for parameter, vals in params.items():
                if not tuple(vals):
                    raise ConfigError(f"{detector}.{parameter}", vals, "must hold at least one value")
        object.__setattr__(
            self, "values", {k: {p: tuple(v) for p, v in d.items()} for k, d in values.items()}
        )

    @classmethod
    def parse(cls, items: Sequence[str]) -> CalibrationGrid:
        """A grid from ``DETECTOR.PARAM=v1,v2,...`` items (the ``--grid`` option).

        Raises:
            ConfigError: an item is malformed.
        """
        values: dict[str, dict[str, tuple[Any, ...]]] = {}
        for item in items:
            key, sep, text = item.partition("=")
            detector, dot, parameter = key.strip().rpartition(".")
            if not (sep and dot and detector and parameter and text.strip()):
                raise ConfigError("grid", item, "expected DETECTOR.PARAM=v1,v2,...")
            try:
                parsed = tuple(_number(v) for v in text.split(","))
            except ValueError:
                raise ConfigError("grid", item, "values must be comma-separated numbers") from None
            values.setdefault(detector, {})[parameter] = parsed
        return cls(values)

    def for_detector(self, config: DetectorConfig) -> dict[str, tuple[Any, ...]]:
        """The values given for ``config`` (by its type, overridden by its name)."""
        return {**self.values.get(config.type, {}), **self.values.get(config.detector_name, {})}


def _number(text: str) -> int | float:
    value = float(text)
    return int(value) if value.is_integer() and "." not in text and "e" not in text.lower() else value
