"""Lazy package exports: a package's public names load from their modules on first use.

The core's package and the reference system's packages export their names this way, so importing
a package is quick and heavy parts (pydantic models here; robosuite, torch or rerun there) load
only when a name that needs them is first used (a module ``__getattr__``, PEP 562).

Example:
    >>> namespace: dict[str, object] = {}
    >>> names, getattr_, dir_ = lazy_exports("json", {"dumps": "json", "JSONDecoder": ".decoder"}, namespace)
    >>> names
    ['JSONDecoder', 'dumps']
    >>> getattr_("dumps")({"a": 1}), "dumps" in namespace
    ('{"a": 1}', True)
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Collection, Iterable, Mapping
from typing import Any

__all__ = ["export_order", "lazy_exports"]


def export_order(name: str) -> tuple[int, str]:
    """The sort key of ``__all__`` (isort style): constants, then classes, then the rest."""
    return (0 if name.isupper() else 1 if name[0].isupper() else 2, name)


def lazy_exports(
    package: str,
    homes: Mapping[str, str],
    namespace: dict[str, Any],
    *,
    submodules: Collection[str] = (),
    extra: Iterable[str] = (),
) -> tuple[list[str], Callable[[str], Any], Callable[[], list[str]]]:
    """``(__all__, __getattr__, __dir__)`` for ``package``.

    Args:
        package: the package's name (its ``__name__``).
        homes: each public name -> the module that defines it, absolute (``"progress_monitor._plan"``)
            or relative to ``package`` with a leading dot (``".runner"``).
        namespace: the package's ``globals()``; a resolved name is cached there, so later lookups
            skip ``__getattr__``.
        submodules: submodules that resolve as attributes (``package.offline``) without an import.
        extra: names the package defines itself that belong in ``__all__`` (``"__version__"``).

    Returns:
        ``__all__`` sorted by :func:`export_order`, and the module's ``__getattr__`` and ``__dir__``.
    """
    names = sorted({*homes, *extra}, key=export_order)

    def __getattr__(name: str) -> Any:
        home = homes.get(name)
        if home is not None:
            value = getattr(importlib.import_module(home, package), name)
        elif name in submodules:
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *names})

    return names, __getattr__, __dir__
