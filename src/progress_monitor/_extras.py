"""How to install an optional extra, as the project is really distributed (from a clone, not an index).

Every "this needs X" message of the project takes its install command from here, so they all agree.

Example:
    >>> install_hint("plot")
    'pip install -e ".[plot]" (from a progress-monitor clone)'
"""

from __future__ import annotations

__all__ = ["install_hint"]


def install_hint(extra: str) -> str:
    """The command that installs ``extra`` (``"sim"``, ``"sim,model,viz"``...) here."""
    return f'pip install -e ".[{extra}]" (from a progress-monitor clone)'
