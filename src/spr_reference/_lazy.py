"""Lazy package exports of the reference system: the core's helper, with homes relative to the package.

Heavy submodules (robosuite, torch, rerun) load on first attribute use.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from progress_monitor import lazy_exports as _core_lazy_exports


def lazy_exports(
    package: str, homes: Mapping[str, str], namespace: dict[str, Any]
) -> tuple[list[str], Callable[[str], Any], Callable[[], list[str]]]:
    """``(__all__, __getattr__, __dir__)`` for ``package``, whose public name ``n`` lives in the
    submodule ``homes[n]`` (relative to ``package``); see :func:`progress_monitor.lazy_exports`."""
    return _core_lazy_exports(package, {name: f".{module}" for name, module in homes.items()}, namespace)
