"""Deprecated preset helpers: :meth:`MonitorConfig.preset` is the one way to get a preset.

:data:`PRESETS` (the names and their factories) lives beside :class:`MonitorConfig`; it is
exported as :data:`progress_monitor.PRESETS`.
"""

from __future__ import annotations

import warnings

from progress_monitor._config import PRESETS, MonitorConfig

__all__ = ["PRESETS", "preset_config"]


def preset_config(name: str) -> MonitorConfig:
    """Deprecated: use :meth:`MonitorConfig.preset`."""
    warnings.warn(
        "preset_config(name) is deprecated; use MonitorConfig.preset(name)", DeprecationWarning, stacklevel=2
    )
    return MonitorConfig.preset(name)
