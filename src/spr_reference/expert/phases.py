"""The phases of the scripted expert's state machine (one pick-and-place goal at a time)."""

from __future__ import annotations

import enum
from typing import Final

__all__ = ["HOLDING", "Phase"]


class Phase(str, enum.Enum):
    """Where the expert is in its current goal."""

    APPROACH = "approach"
    DESCEND = "descend"
    GRASP = "grasp"
    LIFT = "lift"
    TRANSPORT = "transport"
    LOWER = "lower"
    RELEASE = "release"
    RETREAT = "retreat"
    DONE = "done"
    REWIND = "rewind"


HOLDING: Final = frozenset({Phase.LIFT, Phase.TRANSPORT, Phase.LOWER})
"""The phases in which the object is in the hand."""
