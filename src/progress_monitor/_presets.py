"""Named monitor configurations: :meth:`MonitorConfig.preset` is the one way to get one.

:data:`PRESETS` lists them; ``preset_config`` is a deprecated alias of :meth:`MonitorConfig.preset`.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Final

from progress_monitor._config import (
    CountRegressionConfig,
    MonitorConfig,
    RewindConfig,
    TrajectoryStagnationConfig,
)
from progress_monitor._errors import ConfigError

__all__ = ["PRESETS", "build_preset", "preset_config"]


def _paper() -> MonitorConfig:
    """The SPR paper: count window 4 and trajectory window 8 (exact), rewind for 3 queries."""
    return MonitorConfig(
        detectors=(
            CountRegressionConfig(window=4, confirm=2, rise=1, drop=None),
            TrajectoryStagnationConfig(window=8, tolerance=0.0),
        ),
        rewind=RewindConfig(steps=3),
        combine="any",
        parse="lenient",
    )


def _sprvla() -> MonitorConfig:
    """The public SPR evaluation code: counts only (rise by 1 or collapse by 2, confirmed against
    the 3rd and 4th newest readings), no stagnation check, unparseable queries skipped. Each field
    is read on its own, as the public parser does: a flawed trajectory leaves the count readable."""
    return MonitorConfig(
        detectors=(
            CountRegressionConfig(window=4, confirm=2, rise=1, drop=2, on_missing="skip"),
            TrajectoryStagnationConfig(enabled=False),
        ),
        rewind=RewindConfig(steps=3, cooldown=0, max_rewinds=None),
        combine="any",
        parse="lenient",
    )


PRESETS: Final[dict[str, Callable[[], MonitorConfig]]] = {"paper": _paper, "sprvla": _sprvla}
"""Preset name -> factory. ``paper`` follows the method as published; ``sprvla`` reproduces the
released evaluation loop's rules exactly."""


def preset_config(name: str) -> MonitorConfig:
    """Deprecated: use :meth:`MonitorConfig.preset`."""
    warnings.warn(
        "preset_config(name) is deprecated; use MonitorConfig.preset(name)", DeprecationWarning, stacklevel=2
    )
    return build_preset(name)


def build_preset(name: str) -> MonitorConfig:
    """The :class:`MonitorConfig` of preset ``name``; :class:`ConfigError` lists the valid names."""
    try:
        factory = PRESETS[name]
    except (KeyError, TypeError):
        raise ConfigError(
            "preset", name, f"unknown preset; valid names: {', '.join(sorted(PRESETS))}"
        ) from None
    return factory()
