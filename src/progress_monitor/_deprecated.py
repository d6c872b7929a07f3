"""Deprecation aliases: the module paths the package had before its implementation went private.

Each old module (``progress_monitor.monitor``, ``progress_monitor.detectors.base``...) is a file of
two lines that hands its attributes over from the private module now holding the code, with a
:class:`DeprecationWarning` on every attribute taken from it (``from progress_monitor.monitor import
ProgressMonitor`` is one), naming where the name is public. The objects are the same: only the path
is deprecated.

Example:
    >>> import warnings
    >>> import progress_monitor.plan as old
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     plan_class = old.Plan
    >>> import progress_monitor
    >>> plan_class is progress_monitor.Plan, caught[0].category.__name__
    (True, 'DeprecationWarning')
"""

from __future__ import annotations

import importlib
import sys
import types
import warnings
from collections.abc import Callable
from typing import Any

__all__ = ["alias_module"]


class _CallableAlias(types.ModuleType):
    """An alias module named like a function of its package (``offline.calibrate``, ``offline.replay``).

    Importing a submodule binds it on its package under its name, over the function the package
    exported there; calling the alias calls that function, so ``offline.calibrate(...)`` still works.
    """

    _function: Callable[..., Any]

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self._function(*args, **kwargs)


def _public_home(name: str, package: str) -> str | None:
    """The public package that exports ``name``: ``package`` or, failing that, ``progress_monitor``."""
    for home in dict.fromkeys((package, "progress_monitor")):
        if name in getattr(importlib.import_module(home), "__all__", ()):
            return home
    return None


def alias_module(old: str, new: str) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for the deprecated module ``old``, whose code now lives in ``new``.

    Args:
        old: the deprecated module's name (its ``__name__``).
        new: the private module that holds the code.
    """
    package, _, child = old.rpartition(".")

    def __getattr__(name: str) -> Any:
        if name.startswith("__") and name != "__all__":
            raise AttributeError(f"module {old!r} has no attribute {name!r}")
        try:
            value = getattr(importlib.import_module(new), name)
        except AttributeError:
            raise AttributeError(f"module {old!r} has no attribute {name!r}") from None
        home = _public_home(name, package) if name != "__all__" else package
        where = f"import it from {home}" if home is not None else f"{name} is not public API"
        warnings.warn(f"{old} is deprecated; {where}", DeprecationWarning, stacklevel=2)
        return value

    def __dir__() -> list[str]:
        return sorted(dir(importlib.import_module(new)))

    target = getattr(importlib.import_module(new), child, None)
    if callable(target) and not isinstance(target, types.ModuleType):
        module = sys.modules[old]
        module.__class__ = _CallableAlias
        setattr(module, "_function", target)  # noqa: B010 (mypy sees a plain module)
    return __getattr__, __dir__
