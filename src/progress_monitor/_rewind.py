"""The rewind scheduler: which instruction the policy gets, and when a rewind may start."""

from __future__ import annotations

import math
from typing import Any, Final

from progress_monitor._errors import ConfigError, StateError
from progress_monitor._plan import Plan
from progress_monitor.detectors._base import check_int

__all__ = ["REWIND_INSTRUCTION", "ReturnHome", "RewindScheduler"]

REWIND_INSTRUCTION: Final = "return to initial position"
"""The instruction SPR models learned from reversed demonstrations."""


class RewindScheduler:
    """Swaps the task instruction for the rewind instruction for ``steps`` model queries.

    The scheduler is driven once per model query, *after* the query's answer was read:
    :meth:`start` on an anomaly (if :meth:`can_start`), otherwise :meth:`advance`. A recovery that
    changes no instruction (a reverse replay of the recent actions) is counted with
    :meth:`start_replay` in place of :meth:`start`. The
    :attr:`instruction` is what the policy gets at the *next* query. A rewind started after query
    ``t`` puts the rewind instruction in force for queries ``t+1 .. t+steps``; the original
    instruction is back from query ``t+steps+1``.

    Args:
        instruction: the rewind instruction.
        steps: how many model queries a rewind lasts (>= 1; the paper found 3 best).
        cooldown: queries after a rewind ends before another may start (>= 0).
        max_rewinds: the most rewinds per episode, or ``None`` for no limit.

    Example:
        >>> s = RewindScheduler(steps=2)
        >>> s.reset("stack the red cube on the green one")
        >>> s.start(); [s.instruction, s.advance(), s.advance(), s.instruction]
        ['return to initial position', False, True, 'stack the red cube on the green one']
    """

    __slots__ = (
        "_cooldown_left",
        "_original",
        "_remaining",
        "_rewinds",
        "cooldown",
        "max_rewinds",
        "rewind_instruction",
        "steps",
    )

    def __init__(
        self,
        instruction: str = REWIND_INSTRUCTION,
        *,
        steps: int = 3,
        cooldown: int = 0,
        max_rewinds: int | None = None,
    ) -> None:
        if not isinstance(instruction, str) or not instruction.strip():
            raise ConfigError("instruction", instruction, "must be a non-empty string")
        self.rewind_instruction = instruction
        self.steps = check_int("steps", steps, 1)
        self.cooldown = check_int("cooldown", cooldown, 0)
        self.max_rewinds = None if max_rewinds is None else check_int("max_rewinds", max_rewinds, 0)
        self._original: str | None = None
        self._remaining = 0
        self._rewinds = 0
        self._cooldown_left = 0

    def reset(self, instruction: str) -> None:
        """Start an episode with ``instruction`` as the original task instruction."""
        if not isinstance(instruction, str):
            raise ConfigError("instruction", instruction, "must be a string")
        self._original = instruction
        self._remaining = 0
        self._rewinds = 0
        self._cooldown_left = 0

    @property
    def original(self) -> str:
        """The episode's task instruction."""
        if self._original is None:
            raise StateError("RewindScheduler used before reset(instruction)")
        return self._original

    @property
    def active(self) -> bool:
        """Whether the rewind instruction is in force."""
        return self._remaining > 0

    @property
    def remaining(self) -> int:
        """Model queries left in the current rewind (0 when none is active)."""
        return self._remaining

    @property
    def rewinds(self) -> int:
        """How many rewinds started this episode."""
        return self._rewinds

    @property
    def instruction(self) -> str:
        """The instruction for the next model query."""
        if self._remaining > 0:
            return self.rewind_instruction
        return self._original if self._original is not None else self.original  # raises before reset()

    def blocked_by(self) -> str | None:
        """Why a rewind cannot start now (``"rewinding"``, ``"cooldown"``, ``"max_rewinds"``), or None."""
        if self._remaining > 0:
            return "rewinding"
        if self.max_rewinds is not None and self._rewinds >= self.max_rewinds:
            return "max_rewinds"
        if self._cooldown_left > 0:
            return "cooldown"
        return None

    def can_start(self) -> bool:
        """Whether :meth:`start` would start a rewind now."""
        return self.blocked_by() is None

    def start(self, queries: int | None = None) -> None:
        """Start a rewind lasting ``queries`` (default :attr:`steps`) model queries.

        Raises:
            StateError: before :meth:`reset`, or when :meth:`blocked_by` names a reason.
        """
        self._begin(self.steps if queries is None else check_int("queries", queries, 0))

    def start_replay(self) -> None:
        """Count a recovery that changes no instruction (a reverse replay of the recent actions).

        It counts against ``max_rewinds`` like a rewind and its cooldown starts at once; the
        instruction stays the original one, so the next query is answered normally.

        Raises:
            StateError: before :meth:`reset`, or when :meth:`blocked_by` names a reason.

        Example:
            >>> s = RewindScheduler(cooldown=1, max_rewinds=2)
            >>> s.reset("lift the cube")
            >>> s.start_replay(); [s.active, s.rewinds, s.blocked_by(), s.instruction]
            [False, 1, 'cooldown', 'lift the cube']
        """
        self._begin(0)

    def _begin(self, queries: int) -> None:
        reason = self.blocked_by()
        if reason is not None:
            raise StateError(f"cannot start a rewind now: {reason}")
        _ = self.original  # raises before reset()
        self._remaining = queries
        self._rewinds += 1
        if queries == 0:
            self._cooldown_left = self.cooldown

    def stop(self) -> bool:
        """End the rewind in force now, counting this query (as :meth:`advance` does when the
        rewind's last query passes); return True if a rewind was in force."""
        if self._remaining == 0:
            return False
        self._remaining = 1
        return self.advance()

    def advance(self) -> bool:
        """Count one model query; return True if this query ended the rewind in force."""
        if self._remaining > 0:
            self._remaining -= 1
            if self._remaining == 0:
                self._cooldown_left = self.cooldown
                return True
            return False
        if self._cooldown_left > 0:
            self._cooldown_left -= 1
        return False

    def state_dict(self) -> dict[str, Any]:
        """The scheduler's state as plain data."""
        return {
            "original": self._original,
            "remaining": self._remaining,
            "rewinds": self._rewinds,
            "cooldown_left": self._cooldown_left,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a state saved by :meth:`state_dict`."""
        try:
            original = state["original"]
            remaining, rewinds, cooldown_left = (
                int(state["remaining"]),
                int(state["rewinds"]),
                int(state["cooldown_left"]),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise StateError(f"RewindScheduler: bad saved state: {err!r}") from None
        if original is not None and not isinstance(original, str):
            raise StateError(f"RewindScheduler: bad saved instruction {original!r}")
        self._original = original
        self._remaining, self._rewinds, self._cooldown_left = remaining, rewinds, cooldown_left

    def __repr__(self) -> str:
        return (
            f"RewindScheduler(instruction={self.rewind_instruction!r}, steps={self.steps}, "
            f"cooldown={self.cooldown}, max_rewinds={self.max_rewinds})"
        )


class ReturnHome:
    """Tells when a rewind has brought the gripper back to where the episode started.

    The *home* point is the start of the first planned trajectory of the episode (a planned
    trajectory starts at the gripper's current image position, for SPR as for MolmoAct). An answer
    given under the rewind instruction is *home* when its trajectory starts within ``radius``
    pixels of that point. The monitor ends a rewind at the first such answer (``rewind.until =
    "home"``), or after ``rewind.steps`` queries, whichever comes first.

    Args:
        radius: the distance, in pixels of the 256 x 256 plan image, that counts as home (> 0).

    Example:
        >>> from progress_monitor import Point
        >>> home = ReturnHome(radius=10)
        >>> home.observe(Plan(count=2, trajectory=(Point(100, 50), Point(120, 80))))
        >>> home.reached(Plan(count=2, trajectory=(Point(140, 90),))), home.reached(
        ...     Plan(count=2, trajectory=(Point(106, 58), Point(100, 50))))
        (False, True)
    """

    __slots__ = ("_home", "radius")

    def __init__(self, radius: float = 12.0) -> None:
        if isinstance(radius, bool) or not isinstance(radius, (int, float)):
            raise ConfigError("radius", radius, "must be a number > 0")
        if not (math.isfinite(radius) and radius > 0):
            raise ConfigError("radius", radius, "must be a number > 0")
        self.radius = float(radius)
        self._home: tuple[int, int] | None = None

    def reset(self) -> None:
        """Forget the home point (at every episode start)."""
        self._home = None

    @property
    def home(self) -> tuple[int, int] | None:
        """The home point, or ``None`` before a plan with a trajectory was observed."""
        return self._home

    def observe(self, plan: Plan | None) -> None:
        """Take the home point from ``plan`` if none is known yet and it has a trajectory."""
        if self._home is None and plan is not None and plan.trajectory:
            first = plan.trajectory[0]
            self._home = (first[0], first[1])

    def reached(self, plan: Plan | None) -> bool:
        """Whether ``plan``'s trajectory starts within :attr:`radius` of home (False without either)."""
        if self._home is None or plan is None or not plan.trajectory:
            return False
        x, y = plan.trajectory[0]
        return math.hypot(x - self._home[0], y - self._home[1]) <= self.radius

    def state_dict(self) -> dict[str, Any]:
        """The home point as plain data."""
        return {"home": None if self._home is None else list(self._home)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a state saved by :meth:`state_dict`."""
        try:
            home = state["home"]
            point = None if home is None else (int(home[0]), int(home[1]))
            if home is not None and len(home) != 2:
                raise ValueError(f"home must be an (x, y) pair, actual value: {home!r}")
        except (KeyError, TypeError, ValueError, IndexError) as err:
            raise StateError(f"ReturnHome: bad saved state: {err!r}") from None
        self._home = point

    def __repr__(self) -> str:
        return f"ReturnHome(radius={self.radius})"
