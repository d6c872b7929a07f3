"""The plan data model: what a progress-aware policy says about its own progress at one query.

A :class:`Plan` is immutable and validated on construction. Every field is optional, because real
models emit different subsets (MolmoAct has no count; a points-only SPR answer has no descriptions);
``None`` means the field was absent from the answer, and :attr:`Plan.present` lists what was there.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import chain
from typing import Any, Final, NamedTuple

from progress_monitor._errors import PlanError

__all__ = [
    "COORD_MAX",
    "DEPTH_MAX",
    "MAX_COUNT",
    "MAX_DESCRIPTION_LENGTH",
    "MAX_OPENING",
    "MAX_TRAJECTORY_POINTS",
    "MIN_OPENING",
    "OBSERVED_FIELDS",
    "PLAN_FIELDS",
    "Plan",
    "Point",
    "Subtask",
    "description_problem",
]

COORD_MAX: Final = 255
"""Largest image coordinate: points live on the 256 x 256 image the model sees."""
DEPTH_MAX: Final = 127
"""Largest depth code (``<DEPTH_0>`` .. ``<DEPTH_127>``)."""
MAX_COUNT: Final = 64
"""Largest remaining-subtask count accepted; anything above is treated as a corrupt answer."""
MAX_TRAJECTORY_POINTS: Final = 32
"""Largest planned trajectory accepted (SPR and MolmoAct emit at most 5)."""
MAX_DESCRIPTION_LENGTH: Final = 300
"""Longest subtask description accepted, in characters."""
PLAN_FIELDS: Final = ("depth", "count", "subtasks", "trajectory", "actions")
"""The fields of a plan, in the order a model writes them."""
OBSERVED_FIELDS: Final = ("count_confidence", "gripper_opening")
"""Fields a plan carries that no answer text holds: attached by the caller, kept by replay."""
MIN_OPENING: Final = -0.01
"""Smallest gripper opening accepted, in metres (fingers pressed together read a little below 0)."""
MAX_OPENING: Final = 1.0
"""Largest gripper opening accepted, in metres."""

# "and" alone counts too: after ", " it would read as the ", and" separator.
_LEADING_SEPARATOR = re.compile(r"^(?:[,.;:]|and(?:\s|$))", re.IGNORECASE)
_POINT_LIKE = re.compile(r"\[\s*-?\d+\s*,\s*-?\d+\s*\]")


class Point(NamedTuple):
    """An integer image point: ``x`` is the column, ``y`` the row, both in ``[0, 255]``."""

    x: int
    y: int


def _check_coordinate(value: object, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise PlanError(f"{where} must be an integer, actual value: {value!r}")
    if not 0 <= value <= COORD_MAX:
        raise PlanError(f"{where} must be in [0, {COORD_MAX}], actual value: {value}")
    return value


def _point(value: object, where: str) -> Point:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
        raise PlanError(f"{where} must be an (x, y) pair, actual value: {value!r}")
    return Point(_check_coordinate(value[0], f"{where}.x"), _check_coordinate(value[1], f"{where}.y"))


def _is_point(value: object) -> bool:
    """Whether ``value`` is already a valid :class:`Point` (the fast path of :func:`_point`)."""
    return (
        type(value) is Point
        and type(value.x) is int
        and type(value.y) is int
        and 0 <= value.x <= COORD_MAX
        and 0 <= value.y <= COORD_MAX
    )


def description_problem(description: str) -> str | None:
    """Why ``description`` cannot be written into an SPR answer unambiguously, or ``None`` if it can.

    A description must be non-empty, use single spaces (no tabs or line breaks), not start with a
    list separator (``,`` ``.`` ``;`` ``:`` or the word ``and``), contain nothing that reads as a
    point (``[12, 34]``) and be at most :data:`MAX_DESCRIPTION_LENGTH` characters long. Commas,
    periods and brackets are otherwise allowed.
    """
    if not description:
        return "must not be empty"
    if " ".join(description.split()) != description:
        return "must use single spaces, with no leading, trailing or repeated whitespace"
    if len(description) > MAX_DESCRIPTION_LENGTH:
        return f"must be at most {MAX_DESCRIPTION_LENGTH} characters, actual length: {len(description)}"
    if _LEADING_SEPARATOR.match(description):
        return "must not start with a list separator (',', '.', ';', ':' or 'and')"
    if "[" in description and _POINT_LIKE.search(description):
        return "must not contain a bracketed integer pair, which reads as a point"
    return None


@dataclass(frozen=True, slots=True)
class Subtask:
    """One remaining subtask: what to do, and the image point where it completes.

    Args:
        description: a short semantic description, or ``None`` for points-only answers.
        point: the 2D completion point (x = column, y = row), each in ``[0, 255]``.

    Example:
        >>> Subtask("pick up the black bowl", Point(82, 146)).point.x
        82
    """

    description: str | None
    point: Point

    def __post_init__(self) -> None:
        if self.description is not None:
            if not isinstance(self.description, str):
                raise PlanError(
                    f"subtask description must be a string or None, actual value: {self.description!r}"
                )
            problem = description_problem(self.description)
            if problem is not None:
                raise PlanError(f"subtask description {problem}: {self.description!r}")
        if not _is_point(self.point):
            object.__setattr__(self, "point", _point(self.point, "subtask point"))

    @classmethod
    def _from_checked(cls, description: str | None, point: Point) -> Subtask:
        """A subtask whose description passed :func:`description_problem` and whose point is valid."""
        subtask = object.__new__(cls)
        object.__setattr__(subtask, "description", description)
        object.__setattr__(subtask, "point", point)
        return subtask


@dataclass(frozen=True, slots=True)
class Plan:
    """What a progress-aware policy said at one query. Immutable; validated on construction.

    Args:
        count: the number of remaining subtasks, or ``None`` if the answer had none.
        subtasks: the remaining subtasks in order, or ``None`` if absent.
        trajectory: planned 2D gripper trajectory (at most 32 points), or ``None`` if absent.
        depth: depth perception codes in ``[0, 127]``, or ``None`` if absent.
        actions: the action chunk, one row of floats per action, or ``None`` if absent.
        problems: what a lenient parse could not read (empty for a complete answer); not compared.
        count_confidence: the probability in ``[0, 1]`` the policy gave the count it wrote (the
            softmax probability of the count token), or ``None``. It is not part of the answer
            text: the parser never sets it, ``format_plan`` never writes it, and plans are
            compared without it. Attach it with ``dataclasses.replace(plan, count_confidence=p)``.
        gripper_opening: the robot's measured gripper opening at the query, in metres (the
            distance between the fingers), or ``None``. Not something the policy wrote: the
            caller attaches its robot's reading (``dataclasses.replace(plan, gripper_opening=w)``),
            which the :class:`~progress_monitor.detectors.EmptyGrasp` detector reads. Like
            ``count_confidence`` it is not part of the answer text and plans are compared without it.

    Example:
        >>> plan = Plan(count=1, subtasks=(Subtask("open the drawer", Point(10, 20)),),
        ...             trajectory=(Point(5, 5), Point(10, 20)))
        >>> sorted(plan.present)
        ['count', 'subtasks', 'trajectory']
    """

    count: int | None = None
    subtasks: tuple[Subtask, ...] | None = None
    trajectory: tuple[Point, ...] | None = None
    depth: tuple[int, ...] | None = None
    actions: tuple[tuple[float, ...], ...] | None = None
    problems: tuple[str, ...] = field(default=(), compare=False)
    count_confidence: float | None = field(default=None, compare=False)
    gripper_opening: float | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.count is not None:
            if isinstance(self.count, bool) or not isinstance(self.count, int):
                raise PlanError(f"count must be an integer or None, actual value: {self.count!r}")
            if not 0 <= self.count <= MAX_COUNT:
                raise PlanError(f"count must be in [0, {MAX_COUNT}], actual value: {self.count}")
        if self.subtasks is not None:
            subtasks = tuple(self.subtasks)
            if set(map(type, subtasks)) - {Subtask}:  # the loop only when something is not a Subtask
                for i, subtask in enumerate(subtasks):
                    if not isinstance(subtask, Subtask):
                        raise PlanError(f"subtasks[{i}] must be a Subtask, actual value: {subtask!r}")
            described = {s.description is not None for s in subtasks}
            if len(described) > 1:
                raise PlanError("subtasks must all have descriptions or all have none")
            object.__setattr__(self, "subtasks", subtasks)
        if self.trajectory is not None:
            trajectory = tuple(self.trajectory)
            if not all(map(_is_point, trajectory)):
                trajectory = tuple(_point(p, f"trajectory[{i}]") for i, p in enumerate(trajectory))
            if len(trajectory) > MAX_TRAJECTORY_POINTS:
                raise PlanError(
                    f"trajectory must have at most {MAX_TRAJECTORY_POINTS} points, "
                    f"actual length: {len(trajectory)}"
                )
            object.__setattr__(self, "trajectory", trajectory)
        if self.depth is not None:
            depth = tuple(self.depth)
            # Fast path: all plain ints in range (type() is int excludes bool); else find the culprit.
            if depth and (set(map(type, depth)) != {int} or min(depth) < 0 or max(depth) > DEPTH_MAX):
                for i, code in enumerate(depth):
                    if isinstance(code, bool) or not isinstance(code, int) or not 0 <= code <= DEPTH_MAX:
                        raise PlanError(
                            f"depth[{i}] must be an integer in [0, {DEPTH_MAX}], actual value: {code!r}"
                        )
            object.__setattr__(self, "depth", depth)
        if self.actions is not None:
            object.__setattr__(self, "actions", _action_rows(self.actions))
        object.__setattr__(self, "problems", tuple(self.problems))
        if self.count_confidence is not None:
            object.__setattr__(self, "count_confidence", _probability(self.count_confidence))
        if self.gripper_opening is not None:
            object.__setattr__(self, "gripper_opening", _opening(self.gripper_opening))

    @classmethod
    def _from_checked(cls, values: Mapping[str, object], problems: tuple[str, ...]) -> Plan:
        """A plan of field values already checked as :meth:`__post_init__` checks them.

        For the parser, whose readers check each value as they read it (tuples of
        :class:`Subtask`, :class:`Point` and floats; every range and length): validating again
        would double a parse's cost. ``tests/test_parser_fast_paths.py`` checks that every parsed
        plan passes ``Plan(...)`` unchanged.
        """
        plan = object.__new__(cls)
        setattr_ = object.__setattr__
        get = values.get
        for name in PLAN_FIELDS:
            setattr_(plan, name, get(name))
        setattr_(plan, "problems", problems)
        setattr_(plan, "count_confidence", None)
        setattr_(plan, "gripper_opening", None)
        return plan

    @property
    def present(self) -> frozenset[str]:
        """Names of the fields the answer contained (those that are not ``None``)."""
        return frozenset(name for name in PLAN_FIELDS if getattr(self, name) is not None)

    @property
    def next_point(self) -> Point | None:
        """Completion point of the next subtask, or ``None`` when there is none."""
        return self.subtasks[0].point if self.subtasks else None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (lists, ints, floats, strings, ``None``); :meth:`from_dict` inverts it.

        ``count_confidence`` and ``gripper_opening`` are keys only when they are set, so plans
        without them keep their old form.
        """
        return {
            "count": self.count,
            "subtasks": None
            if self.subtasks is None
            else [{"description": s.description, "point": list(s.point)} for s in self.subtasks],
            "trajectory": None if self.trajectory is None else [list(p) for p in self.trajectory],
            "depth": None if self.depth is None else list(self.depth),
            "actions": None if self.actions is None else [list(row) for row in self.actions],
            "problems": list(self.problems),
            **({} if self.count_confidence is None else {"count_confidence": self.count_confidence}),
            **({} if self.gripper_opening is None else {"gripper_opening": self.gripper_opening}),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Plan:
        """Build a plan from :meth:`to_dict` output; raises :class:`PlanError` on bad values."""
        if not isinstance(data, Mapping):
            raise PlanError(f"a plan dict must be a mapping, actual value: {data!r}")
        unknown = set(data) - {*PLAN_FIELDS, *OBSERVED_FIELDS, "problems"}
        if unknown:
            raise PlanError(f"unknown plan fields: {sorted(unknown)}")
        subtasks = data.get("subtasks")
        trajectory = data.get("trajectory")
        try:
            return cls(
                count=data.get("count"),
                subtasks=None
                if subtasks is None
                else tuple(Subtask(s.get("description"), s["point"]) for s in subtasks),
                trajectory=None if trajectory is None else tuple(trajectory),
                depth=data.get("depth"),
                actions=data.get("actions"),
                problems=tuple(data.get("problems", ())),
                count_confidence=data.get("count_confidence"),
                gripper_opening=data.get("gripper_opening"),
            )
        except (TypeError, KeyError, AttributeError) as err:
            raise PlanError(f"malformed plan dict: {err}") from None


def _probability(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PlanError(f"count_confidence must be a number in [0, 1] or None, actual value: {value!r}")
    if not (math.isfinite(value) and 0 <= value <= 1):
        raise PlanError(f"count_confidence must be in [0, 1], actual value: {value!r}")
    return float(value)


def _opening(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PlanError(f"gripper_opening must be a finite number of metres or None, actual value: {value!r}")
    if not MIN_OPENING <= value <= MAX_OPENING:
        raise PlanError(
            f"gripper_opening must be in [{MIN_OPENING}, {MAX_OPENING}] metres, actual value: {value!r}"
        )
    return float(value)


def _action_rows(rows: Iterable[Iterable[float]]) -> tuple[tuple[float, ...], ...]:
    # Fast path: a tuple of equal-width tuples of finite floats is kept as it is (a sum that
    # overflows only sends finite values the slow way).
    if type(rows) is tuple and not set(map(type, rows)) - {tuple}:
        values = list(chain.from_iterable(rows))
        if len(set(map(len, rows))) <= 1 and set(map(type, values)) <= {float} and math.isfinite(sum(values)):
            return rows
    try:
        out = tuple(tuple(float(v) for v in row) for row in rows)
    except (TypeError, ValueError) as err:
        raise PlanError(f"actions must be rows of numbers: {err}") from None
    widths = {len(row) for row in out}
    if len(widths) > 1:
        raise PlanError(f"action rows must all have the same length, actual lengths: {sorted(widths)}")
    for i, row in enumerate(out):
        for j, v in enumerate(row):
            if not math.isfinite(v):
                raise PlanError(f"actions[{i}][{j}] must be finite, actual value: {v}")
    return out
