"""``ReverseReplay``: model-free recovery for policies never trained to rewind.

The vocabulary of reversing motion lives here and is shared with the data side (the reference
system's rewind demonstrations play a demo backwards with :func:`reverse_motion`): the delta
dimensions negated (:data:`DELTA_DIMS`), the gripper command's index (:data:`GRIPPER_INDEX`) and
open value (:data:`GRIPPER_OPEN`), and the gripper modes (:data:`GripperReplay`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from typing import Any, Final, Literal

from progress_monitor._errors import ConfigError, StateError
from progress_monitor.detectors._base import check_int

__all__ = [
    "DELTA_DIMS",
    "GRIPPER_INDEX",
    "GRIPPER_MODES",
    "GRIPPER_OPEN",
    "GripperReplay",
    "ReverseReplay",
    "reverse_motion",
]

GripperReplay = Literal["hold", "reverse", "open"]
"""How :class:`ReverseReplay` sets the gripper command while it backs the arm out.

- ``"hold"``: keep the last executed gripper command (an object in hand stays in hand).
- ``"reverse"``: replay the recorded gripper commands in reverse order (undo grasps too).
- ``"open"``: command the gripper open (``open_value``) throughout.
"""
GRIPPER_MODES: Final[tuple[GripperReplay, ...]] = ("hold", "reverse", "open")
"""The valid :data:`GripperReplay` values."""
DELTA_DIMS: Final[tuple[int, ...]] = (0, 1, 2, 3, 4, 5)
"""The delta dimensions of a 7-D OSC_POSE-style action (translation, rotation): negated to reverse."""
GRIPPER_INDEX: Final = 6
"""Index of the gripper command in a 7-D action."""
GRIPPER_OPEN: Final = -1.0
"""The gripper command that opens (robosuite, LIBERO)."""

Action = tuple[float, ...]


def reverse_motion(
    actions: Iterable[Sequence[float]],
    *,
    negate: Sequence[int] = DELTA_DIMS,
    gripper_index: int | None = GRIPPER_INDEX,
    gripper: GripperReplay = "hold",
    open_value: float = GRIPPER_OPEN,
) -> tuple[Action, ...]:
    """The actions that undo ``actions`` (oldest first): newest first, the ``negate`` dimensions
    negated, the gripper command per ``gripper`` (``"hold"``: the last one of ``actions``,
    ``"reverse"``: each row's own, ``"open"``: ``open_value``).

    Rows are taken as they are (:meth:`ReverseReplay.checked` validates recorded ones).

    Example:
        >>> reverse_motion([(0.1, 0, 0, 0, 0, 0, -1), (0.2, 0, 0, 0, 0, 0, 1)], gripper="open")[0]
        (-0.2, -0.0, -0.0, -0.0, -0.0, -0.0, -1.0)
    """
    recorded = [tuple(float(v) for v in action) for action in actions]
    if not recorded:
        return ()
    g = gripper_index
    last_grip = recorded[-1][g] if g is not None else 0.0
    out = []
    for action in reversed(recorded):
        row = list(action)
        for i in negate:
            row[i] = -row[i]
        if g is not None:
            if gripper == "hold":
                row[g] = last_grip
            elif gripper == "open":
                row[g] = float(open_value)
        out.append(tuple(row))
    return tuple(out)


class ReverseReplay:
    """Backs the arm out along the way it came: the recent delta actions, negated, newest first.

    It records the actions the robot executed (the monitor records each query's action chunk) and,
    on a rewind, hands back the last ``horizon`` of them in reverse order with the translation and
    rotation deltas negated. For delta-action policies (OSC_POSE style) this retraces the recent
    motion, as SPR's learned ``return to initial position`` does, without any trained behaviour.

    Args:
        horizon: how many recent actions to undo (>= 1; e.g. 3 chunks of 8).
        negate: indices of the action dimensions to negate (translation and rotation deltas).
        gripper_index: index of the gripper command, or ``None`` if actions have none.
        gripper: the gripper policy (see :data:`GripperReplay`).
        open_value: the command that opens the gripper (robosuite: -1).

    Example:
        >>> replay = ReverseReplay(horizon=2)
        >>> replay.record([(0.1, 0, 0, 0, 0, 0, -1), (0.2, 0, 0, 0, 0, 0, 1)])
        >>> [a[0] for a in replay.recovery_actions()], replay.recovery_actions()[0][6]
        ([-0.2, -0.1], 1.0)
    """

    __slots__ = ("_actions", "gripper", "gripper_index", "horizon", "negate", "open_value")

    def __init__(
        self,
        horizon: int = 24,
        *,
        negate: Sequence[int] = DELTA_DIMS,
        gripper_index: int | None = GRIPPER_INDEX,
        gripper: GripperReplay = "hold",
        open_value: float = GRIPPER_OPEN,
    ) -> None:
        self.horizon = check_int("horizon", horizon, 1)
        self.negate = tuple(check_int("negate", i, 0) for i in negate)
        self.gripper_index = None if gripper_index is None else check_int("gripper_index", gripper_index, 0)
        if gripper not in GRIPPER_MODES:
            raise ConfigError("gripper", gripper, f"must be one of {', '.join(GRIPPER_MODES)}")
        if self.gripper_index is not None and self.gripper_index in self.negate:
            raise ConfigError("gripper_index", gripper_index, "must not also be in negate")
        if not math.isfinite(open_value):
            raise ConfigError("open_value", open_value, "must be finite")
        self.gripper: GripperReplay = gripper
        self.open_value = float(open_value)
        self._actions: deque[Action] = deque(maxlen=self.horizon)

    def reset(self) -> None:
        """Forget the recorded actions."""
        self._actions.clear()

    def checked(self, actions: Iterable[Sequence[float]]) -> tuple[Action, ...]:
        """The actions as float rows, all checked; records nothing.

        Raises:
            ConfigError: naming the first row that is not a sequence of finite numbers at least
                as wide as the negated and gripper indices need.
        """
        width = 1 + max((*self.negate, -1 if self.gripper_index is None else self.gripper_index))
        rows = []
        if not isinstance(actions, Iterable) or isinstance(actions, (str, bytes)):
            raise ConfigError("actions", actions, "must be a sequence of actions")
        for i, action in enumerate(actions):
            try:
                if isinstance(action, (str, bytes)):
                    raise TypeError
                row = tuple(float(v) for v in action)
            except (TypeError, ValueError):
                raise ConfigError(f"actions[{i}]", action, "must be a sequence of numbers") from None
            if len(row) < width:
                raise ConfigError(f"actions[{i}]", action, f"must have at least {width} dimensions")
            if not all(math.isfinite(v) for v in row):
                raise ConfigError(f"actions[{i}]", action, "must be finite")
            rows.append(row)
        return tuple(rows)

    def record(self, actions: Iterable[Sequence[float]]) -> None:
        """Record executed actions, oldest first; all or none (a bad row records nothing).

        Raises:
            ConfigError: a row is bad (see :meth:`checked`).
        """
        self._actions.extend(self.checked(actions))

    def __len__(self) -> int:
        return len(self._actions)

    def recovery_actions(self) -> tuple[Action, ...]:
        """The actions that undo the recorded motion: :func:`reverse_motion` of them."""
        return reverse_motion(
            self._actions,
            negate=self.negate,
            gripper_index=self.gripper_index,
            gripper=self.gripper,
            open_value=self.open_value,
        )

    def state_dict(self) -> dict[str, Any]:
        """The recorded actions as plain data."""
        return {"actions": [list(a) for a in self._actions]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore actions saved by :meth:`state_dict`."""
        try:
            actions = [tuple(float(v) for v in a) for a in state["actions"]]
        except (KeyError, TypeError, ValueError) as err:
            raise StateError(f"ReverseReplay: bad saved state: {err!r}") from None
        self._actions.clear()
        self._actions.extend(actions)

    def __repr__(self) -> str:
        return (
            f"ReverseReplay(horizon={self.horizon}, negate={self.negate}, "
            f"gripper_index={self.gripper_index}, gripper={self.gripper!r})"
        )
