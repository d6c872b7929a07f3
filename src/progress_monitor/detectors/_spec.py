"""``DetectorConfig``: the settings of one detector, the unit a :class:`MonitorConfig` lists.

Every detector type has one settings class: a frozen pydantic model with a ``type`` tag (its
registry name, see :mod:`progress_monitor.detectors._registry`), an optional ``name`` (what its
anomalies report; default: the type), ``enabled``, its own parameters, and :meth:`build`. Its
``calibration`` table says which parameters ``progress-monitor calibrate`` searches and in which
direction firing is monotone, from which :meth:`~DetectorConfig.calibration_chains` builds the
ordered chains (see ``docs/detectors.md``).
"""

from __future__ import annotations

import abc
import itertools
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar, Literal, NamedTuple

from pydantic import Field

from progress_monitor._config_base import _Config
from progress_monitor._errors import ConfigError

if TYPE_CHECKING:
    from progress_monitor.detectors._base import Detector

__all__ = ["Axis", "DetectorConfig"]


class Axis(NamedTuple):
    """One calibrated parameter: the default values searched, and which way is conservative.

    ``conservative``: ``"high"`` (a larger value fires less often, e.g. a window), ``"low"`` (a
    smaller value fires less often, e.g. a tolerance) or ``"split"`` (firing is not monotone in it:
    one chain per value).
    """

    values: tuple[Any, ...]
    conservative: Literal["high", "low", "split"]


class DetectorConfig(_Config):
    """Base of every detector's settings (subclasses set ``type`` to a ``Literal`` of their name).

    Attributes:
        type: the registry name of the detector type.
        name: the name its anomalies report (``None``: the type's default name).
        enabled: a disabled detector records nothing and never fires.
    """

    type: str
    name: str | None = Field(None, min_length=1, description="reported in anomalies; default: the type")
    enabled: bool = True

    label: ClassVar[str] = ""
    """A short label (``count``, ``stagnation``...): per-detector replay rows are ``CONFIG:LABEL``."""
    calibration: ClassVar[Mapping[str, Axis]] = {}
    """Parameter -> :class:`Axis`, in the order the chain relaxes them (round robin)."""
    fitted: ClassVar[bool] = False
    """Whether calibration fits this detector's chain to a profile of successes (see ProgressStall)."""

    @classmethod
    def type_name(cls) -> str:
        """The registry name (the default of ``type``)."""
        return str(cls.model_fields["type"].default)

    @property
    def detector_name(self) -> str:
        """The name the built detector reports: ``name``, else the type."""
        return self.name or self.type

    @property
    def short_label(self) -> str:
        """``name`` when given, else the type's short label."""
        return self.name or self.label or self.type

    @abc.abstractmethod
    def build(self) -> Detector:
        """The detector these settings describe (every detector type defines it: a config class
        without it cannot be instantiated; pydantic's model metaclass derives from ``ABCMeta``)."""

    def regression_latency(self) -> tuple[int, int] | None:
        """``(settle, within)``: after ``settle`` queries at one count, a count that rises (by the
        detector's ``rise``) and stays fires within ``within`` queries; ``None``: no such promise.
        :mod:`progress_monitor.testing` checks it."""
        return None

    def progress_bounds(self) -> dict[str, int]:
        """What an episode that makes progress must respect for this detector never to fire on it.

        Keys (absent: no constraint): ``max_plateau`` (queries at one count before the next lower
        one), ``max_queries`` (episode length), ``min_move`` (pixels the planned trajectory moves
        per query), ``max_decrease`` (count decrease per query). :mod:`progress_monitor.testing`
        checks the promise.
        """
        return {}

    def with_params(self, **params: Any) -> DetectorConfig:
        """A validated copy with ``params`` changed."""
        return type(self).model_validate({**self.model_dump(), **params})  # type: ignore[no-any-return]

    def calibration_axes(self, grid: Mapping[str, Sequence[Any]] | None = None) -> dict[str, Axis]:
        """The calibration axes with ``grid`` (parameter -> values) overriding the default values.

        Raises:
            ConfigError: ``grid`` names a parameter that is not calibrated, or gives no value.
        """
        grid = dict(grid or {})
        unknown = sorted(set(grid) - set(self.calibration))
        if unknown:
            valid = ", ".join(self.calibration) or "none"
            raise ConfigError(
                f"{self.type}.{unknown[0]}", grid[unknown[0]], f"not a calibrated parameter; valid: {valid}"
            )
        axes = {}
        for name, axis in self.calibration.items():
            values = tuple(grid.get(name, axis.values))
            if not values:
                raise ConfigError(f"{self.type}.{name}", values, "must hold at least one value")
            axes[name] = Axis(values, axis.conservative)
        return axes

    def calibration_chains(
        self, grid: Mapping[str, Sequence[Any]] | None = None
    ) -> list[tuple[DetectorConfig, ...]]:
        """The ordered chains calibration searches, most conservative configuration first.

        One chain per combination of ``"split"`` values; along a chain the monotone parameters
        relax one notch at a time, round robin, from the most to the least conservative corner.
        Values that are invalid with the chain's other settings are left out.

        Raises:
            ConfigError: a parameter keeps no valid value in some chain.
        """
        axes = self.calibration_axes(grid)
        split = [(n, sorted(set(a.values))) for n, a in axes.items() if a.conservative == "split"]
        monotone = [
            (n, sorted(set(a.values), reverse=a.conservative == "high"))
            for n, a in axes.items()
            if a.conservative != "split"
        ]
        chains: list[tuple[DetectorConfig, ...]] = []
        for combo in itertools.product(*(values for _, values in split)):
            fixed = {n: v for (n, _), v in zip(split, combo, strict=True)}
            dims = []
            for name, values in monotone:
                valid = [v for v in values if self._accepts({**fixed, name: v})]
                if not valid:
                    where = ", ".join(f"{k}={v}" for k, v in fixed.items())
                    raise ConfigError(f"{self.type}.{name}", tuple(values), f"no valid value with {where}")
                dims.append((name, valid))
            chains.append(tuple(self.with_params(**fixed, **params) for params in _round_robin(dims)))
        return chains

    def _accepts(self, params: Mapping[str, Any]) -> bool:
        try:
            self.with_params(**params)
        except ConfigError:
            return False
        return True


def _round_robin(dims: list[tuple[str, list[Any]]]) -> list[dict[str, Any]]:
    """From the first value of every dimension, advance one dimension a notch at a time, in turn."""
    position = [0] * len(dims)

    def at() -> dict[str, Any]:
        return {name: values[p] for (name, values), p in zip(dims, position, strict=True)}

    out = [at()]
    while any(p < len(values) - 1 for p, (_, values) in zip(position, dims, strict=True)):
        for d, (_, values) in enumerate(dims):
            if position[d] < len(values) - 1:
                position[d] += 1
                out.append(at())
    return out
