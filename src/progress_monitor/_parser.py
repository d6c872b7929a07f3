"""Reading model answers (SPR, MolmoAct) into :class:`~progress_monitor.Plan` values.

The parser looks for the known phrases (case-insensitive, any whitespace between words), reads the
value after each, and ignores all other text. The grammar, strict and lenient behaviour and the
limits are in ``docs/format.md``. All patterns are bounded: no input makes them backtrack
catastrophically.

Over 400 lines: one grammar. The field patterns, the per-field readers and the strict and lenient
rules share their tables and positions; ``docs/format.md`` documents them as one.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from itertools import chain
from typing import Final

import progress_monitor._fast_readers as _fast
from progress_monitor._actions import ActionDecoder
from progress_monitor._errors import PlanError, PlanParseError
from progress_monitor._plan import (
    COORD_MAX,
    DEPTH_MAX,
    MAX_COUNT,
    MAX_TRAJECTORY_POINTS,
    Plan,
    Point,
    Subtask,
    description_problem,
)

__all__ = ["MAX_TEXT_LENGTH", "parse_for_monitor", "parse_plan"]

MAX_TEXT_LENGTH: Final = 65536
"""Longest answer accepted, in characters (64 KiB); longer text is rejected unread."""

# Every phrase starts with [tT<] outside the case-insensitive groups, so that the regex engine
# can skip ahead to those characters instead of trying all alternatives at every position.
_FIELD: Final = re.compile(
    r"""[tT<](?:
      (?P<depth>(?i:he\s+depth\s+map\s+(?:of\s+the\s+(?:first\s+)?image\s+)?is\b))
    | (?P<depth_start>(?i:depth_start>))
    | (?P<count>(?i:he\s+number\s+of\s+(?:remaining\s+)?subtasks?\s+is\b))
    | (?P<goals>(?i:he\s+subtask\s+goals\s+are\b(?:\s*:)?))
    | (?P<positions>(?i:he\s+positions\s+of\s+(?:the\s+)?subtask\s+goals\s+are\b(?:\s*:)?))
    | (?P<trajectory>(?i:he\s+trajectory\s+of\s+the\s+(?:(?P<arm>left|right)\s+)?end\s+effector\s+
                         (?:in\s+the\s+first\s+image\s+)?(?:to\s+reach\s+the\s+next\s+subtask\s+goal\s+)?is\b))
    | (?P<actions>(?i:he\s+action\s+that\s+the\s+robot\s+should\s+take\s+is\b))
    )""",
    re.VERBOSE,
)
# What looks like the start of a known field's phrase, up to its verb: a match that is not a phrase
# _FIELD reads (and is not inside a value just read) is reported instead of silently ignored.
# Bounded: at most 80 characters between the words and the verb, no sentence punctuation.
_NEAR_FIELD: Final = re.compile(
    r"""[tT](?i:he\s+(?:
      (?P<depth>depth\s+map)
    | (?P<count>number\s+of\s+(?:remaining\s+)?subtasks?)
    | (?P<subtasks>subtask\s+goals|positions\s+of\s+(?:the\s+)?subtask\s+goals)
    | (?P<trajectory>trajectory\s+of\s+the)
    | (?P<actions>action\s+that\s+the\s+robot\s+should\s+take)
    )\b[^.,;:!?\[\]<>]{0,80}?\b(?:is|are)\b)""",
    re.VERBOSE,
)
_PHRASE_STARTS: Final = frozenset("tT<")
_FIELD_OF_GROUP: Final = {"depth_start": "depth", "goals": "subtasks", "positions": "subtasks"}

_DEPTH_START: Final = re.compile(r"\s*<depth_start>", re.IGNORECASE)
_DEPTH_TOKEN: Final = re.compile(r"\s*<depth_(\d+)>", re.IGNORECASE)
_DEPTH_END: Final = re.compile(r"\s*<depth_end>", re.IGNORECASE)

_COUNT_VALUE: Final = re.compile(r"\s*([-+]?\d+)(?!\w|\.\d)")

# The same language as plan.description_problem's point check: a description never holds one.
_POINT: Final = re.compile(r"\[\s*(-?\d+)\s*,\s*(-?\d+)\s*\]")
_POINT_LIST: Final = re.compile(
    r"\s*\[\s*(?:\[\s*-?\d+\s*,\s*-?\d+\s*\](?:\s*,\s*\[\s*-?\d+\s*,\s*-?\d+\s*\])*)?\s*\]"
)
_LIST_END: Final = re.compile(r"\s*(?:\.|\Z)")
_GOAL_SEPARATOR: Final = re.compile(r"\s*(?:[,;](?:\s*and(?=\s))?|and(?=\s))", re.IGNORECASE)
_SPACE: Final = re.compile(r"\s*")

_NUMBER: Final = r"[-+]?(?:(?:\d+(?:\.\d*)?|\.\d+)(?:e[-+]?\d+)?|nan|inf(?:inity)?)"
_NUMBER_ROW: Final = re.compile(rf"\s*\[\s*((?:{_NUMBER})(?:\s*,\s*(?:{_NUMBER}))*)?\s*\]", re.IGNORECASE)
_PLAIN_ROW: Final = re.compile(r"\s*\[([-+0-9.eE,\s]*)\]")
_NUMBER_FULL: Final = re.compile(rf"(?:{_NUMBER})\Z", re.IGNORECASE)
_OPEN: Final = re.compile(r"\s*\[")
_CLOSE: Final = re.compile(r"\s*\]")
_COMMA_OR_CLOSE: Final = re.compile(r"\s*([,\]])")
_ELEMENT: Final = re.compile(r"""\s*(?:'([^']*)'|"([^"]*)"|([^\s,\[\]'"]+))""")

_Rows = tuple[tuple[float, ...], ...]
_Element = tuple[str, int, bool]  # text, position, reads as a number


def parse_plan(text: str, *, strict: bool = True, action_decoder: ActionDecoder | None = None) -> Plan:
    """Read a model answer into a :class:`~progress_monitor.Plan`.

    A field whose phrase is absent is ``None`` (MolmoAct writes no count). In strict mode a field
    whose phrase is present but whose value cannot be read, or is out of range, raises; so do an
    empty, oversized or non-``str`` answer and one with no known phrase. In lenient mode such
    fields are ``None`` and each problem is a string in :attr:`Plan.problems`; nothing raises.

    Args:
        text: the answer, at most :data:`MAX_TEXT_LENGTH` characters.
        strict: raise on the first problem (``True``) or record it and go on (``False``).
        action_decoder: decodes action tokens; needed only when the actions are tokens.

    Returns:
        The plan, immutable.

    Raises:
        PlanParseError: in strict mode, naming the field, the position and what was wrong.

    Example:
        >>> plan = parse_plan("The number of subtasks is 2. The subtask goals are: pick up the "
        ...                   "bowl at [82, 146] and place it on the plate at [178, 89].")
        >>> plan.count, plan.subtasks[1].description, plan.next_point
        (2, 'place it on the plate', Point(x=82, y=146))
        >>> parse_plan("The number of subtasks is 99.", strict=False).problems[0]
        "count: must be in [0, 64], actual value: 99 (at character 26: 'e number of subtasks is 99.')"
    """
    values, errors = _scan(text, strict, action_decoder)
    # The readers check every value as Plan.__post_init__ would: no second pass.
    return Plan._from_checked(values, tuple(map(str, errors)))


def parse_for_monitor(
    text: str, *, strict: bool = False, action_decoder: ActionDecoder | None = None
) -> tuple[Plan | None, str | None]:
    """How the monitor (live, and offline replay) reads an answer: ``(plan or None, problem or None)``.

    The monitor never reads the actions, so the action field never decides whether an answer is
    readable: action tokens without a decoder, or a malformed action list, leave ``actions=None``
    and are reported in the problem string only. With ``strict=False`` every other field is read
    on its own, as the public SPR code does (a trajectory x of 256 leaves the count readable);
    with ``strict=True`` a flaw in any other field makes the whole answer unreadable (``None``).
    An answer from which no field but the actions could be read is ``None`` either way.

    Example:
        >>> text = "The number of subtasks is 2. The trajectory of the end effector is [[256, 0]]."
        >>> plan, problem = parse_for_monitor(text)
        >>> plan.count, plan.trajectory, problem.split(" (at")[0]
        (2, None, 'trajectory: x must be in [0, 255], actual value: 256')
        >>> parse_for_monitor(text, strict=True)[0] is None
        True
    """
    values, errors = _scan(text, False, action_decoder)
    problem = "; ".join(str(err) for err in errors) or None
    if strict and any(err.field != "actions" for err in errors):
        return None, problem
    if not any(value is not None for field, value in values.items() if field != "actions"):
        return None, problem or "the answer holds none of count, subtasks, trajectory or depth"
    return Plan._from_checked(values, tuple(map(str, errors))), problem


def _scan(
    text: str, strict: bool, action_decoder: ActionDecoder | None
) -> tuple[dict[str, object], list[PlanParseError]]:
    """The field values read and the problems met (strict: the first problem raises)."""
    if not isinstance(text, str):
        detail = f"the answer must be a str, actual type: {type(text).__name__}"
        return {}, [_text_problem(detail, "", strict)]
    if len(text) > MAX_TEXT_LENGTH:
        detail = f"the answer must be at most {MAX_TEXT_LENGTH} characters, actual length: {len(text)}"
        return {}, [_text_problem(detail, text, strict)]
    if not text or text.isspace():
        return {}, [_text_problem("the answer is empty", text, strict)]

    values: dict[str, object] = {}
    first_seen: dict[str, int] = {}
    errors: list[PlanParseError] = []
    spans: list[tuple[int, int]] = []  # (phrase start, value end) of every phrase read
    pos = 0
    while (match := _FIELD.search(text, pos)) is not None:
        group = match.lastgroup or ""
        field = _FIELD_OF_GROUP.get(group, group)
        # A bimanual answer writes the left, then the right end effector: each is its own slot,
        # and the plan keeps the first trajectory written.
        arm = match.group("arm")  # only the trajectory phrase names an arm
        slot = field if arm is None else f"{field}:{arm.lower()}"
        try:
            if slot in first_seen:
                detail = f"appears more than once (first at character {first_seen[slot]})"
                raise _error(field, detail, text, match.start())
            first_seen[slot] = match.start()
            value, pos = _READERS[group](text, match.end(), action_decoder)
            if field not in values:
                values[field] = value
            spans.append((match.start(), pos))
        except PlanParseError as err:
            if strict:
                raise
            values.setdefault(field, None)
            errors.append(err)
            pos = match.end()
            spans.append((match.start(), pos))
    errors.extend(_unread_phrases(text, spans, strict))
    if not values and not errors:
        detail = (
            "found none of the known phrases (depth map, number of subtasks, subtask goals, "
            "trajectory, action)"
        )
        errors.append(_text_problem(detail, text, strict))
    return values, errors


def _unread_phrases(text: str, spans: list[tuple[int, int]], strict: bool) -> list[PlanParseError]:
    """A known field's phrase that the parser does not read, outside every value read, is a problem.

    A phrase directly followed by a value read by another phrase (``... is <DEPTH_START>``) is not.
    """
    starts = {start for start, _ in spans}
    errors = []
    for near in _fast.near_fields(_NEAR_FIELD, text, spans):
        if _skip(text, near.end()) in starts:
            continue
        field = near.lastgroup or "text"
        phrase = " ".join(near.group().split())
        error = _error(
            field,
            f"the phrase {phrase!r} is not one the parser reads (see docs/format.md)",
            text,
            near.start(),
        )
        if strict:
            raise error
        errors.append(error)
    return errors


def _text_problem(detail: str, text: str, strict: bool) -> PlanParseError:
    error = PlanParseError(detail, field="text", text=text, position=0)
    if strict:
        raise error
    return error


def _skip(text: str, pos: int) -> int:
    """Position of the first non-space character at or after ``pos``."""
    space = _SPACE.match(text, pos)
    return pos if space is None else space.end()


def _error(field: str, detail: str, text: str, position: int) -> PlanParseError:
    return PlanParseError(detail, field=field, text=text, position=position)


def _short(digits: str) -> str:
    return digits if len(digits) <= 20 else digits[:20] + "..."


def _integer(digits: str, low: int, high: int, what: str, field: str, text: str, pos: int) -> int:
    # Bounded before int(): a 5000-digit number must not hit int()'s own digit limit.
    stripped = digits.lstrip("+-").lstrip("0")
    value = int(digits) if len(stripped) <= 6 else None
    if value is None or not low <= value <= high:
        detail = f"{what} must be in [{low}, {high}], actual value: {_short(digits)}".lstrip()
        raise _error(field, detail, text, pos)
    return value


def _read_depth(text: str, pos: int, decoder: ActionDecoder | None) -> tuple[tuple[int, ...], int]:
    start = _DEPTH_START.match(text, pos)
    if start is None:
        raise _error("depth", "expected <DEPTH_START>", text, _skip(text, pos))
    return _read_depth_codes(text, start.end(), decoder)


def _read_depth_codes(text: str, pos: int, _: ActionDecoder | None) -> tuple[tuple[int, ...], int]:
    fast = _fast.depth_codes(text, pos)  # what format_plan writes
    return fast if fast is not None else _read_depth_tokens(text, pos)


def _read_depth_tokens(text: str, pos: int) -> tuple[tuple[int, ...], int]:
    """Depth codes token by token (lower case, whitespace, bad codes), to report the position."""
    codes_list: list[int] = []
    while (closing := _DEPTH_END.match(text, pos)) is None:
        token = _DEPTH_TOKEN.match(text, pos)
        if token is None:
            where = _skip(text, pos)
            what = "missing <DEPTH_END>" if where == len(text) else "expected <DEPTH_k> or <DEPTH_END>"
            raise _error("depth", what, text, where)
        codes_list.append(
            _integer(token.group(1), 0, DEPTH_MAX, "a depth code", "depth", text, token.start(1))
        )
        pos = token.end()
    return tuple(codes_list), closing.end()


def _read_count(text: str, pos: int, _: ActionDecoder | None) -> tuple[int, int]:
    match = _COUNT_VALUE.match(text, pos)
    if match is None:
        where = _skip(text, pos)
        raise _error("count", "expected an integer", text, where)
    value = _integer(match.group(1), 0, MAX_COUNT, "", "count", text, match.start(1))
    return value, match.end()


def _point(match: re.Match[str], field: str, text: str) -> Point:
    xs, ys = match.group(1, 2)
    if len(xs) <= 3 and len(ys) <= 3:  # fast path; _integer also guards against huge numbers
        x, y = int(xs), int(ys)
        if 0 <= x <= COORD_MAX and 0 <= y <= COORD_MAX:
            return Point(x, y)
    x = _integer(xs, 0, COORD_MAX, "x", field, text, match.start(1))
    y = _integer(ys, 0, COORD_MAX, "y", field, text, match.start(2))
    return Point(x, y)


def _read_points(text: str, pos: int, field: str) -> tuple[tuple[Point, ...], int]:
    if (fast := _fast.json_points(text, _skip(text, pos))) is not None:
        return fast
    listed = _POINT_LIST.match(text, pos)
    if listed is None:
        raise _error(field, "expected a list of [x, y] points", text, _list_problem(text, pos))
    points = tuple(_point(m, field, text) for m in _POINT.finditer(text, pos, listed.end()))
    return points, listed.end()


def _list_problem(text: str, pos: int) -> int:
    """Position of the first character where a point list stops being well formed."""
    opened = _OPEN.match(text, pos)
    if opened is None:
        return _skip(text, pos)
    pos = opened.end()
    if (closed := _CLOSE.match(text, pos)) is not None:
        return closed.end()
    while True:
        pos = _skip(text, pos)
        point = _POINT.match(text, pos)
        if point is None:
            return pos
        after = _COMMA_OR_CLOSE.match(text, point.end())
        if after is None or after.group(1) == "]":
            return _skip(text, point.end()) if after is None else after.end()
        pos = after.end()


def _read_trajectory(text: str, pos: int, _: ActionDecoder | None) -> tuple[tuple[Point, ...], int]:
    points, end = _read_points(text, pos, "trajectory")
    if len(points) > MAX_TRAJECTORY_POINTS:
        raise _error(
            "trajectory",
            f"a trajectory must have at most {MAX_TRAJECTORY_POINTS} points, actual length: {len(points)}",
            text,
            _skip(text, pos),
        )
    return points, end


def _read_positions(text: str, pos: int, _: ActionDecoder | None) -> tuple[tuple[Subtask, ...], int]:
    points, end = _read_points(text, pos, "subtasks")
    return tuple([Subtask._from_checked(None, p) for p in points]), end


def _list_end(text: str, pos: int) -> int | None:
    """Where a goal list that may end at ``pos`` ends: a period, the end, or the next phrase."""
    after_space = _skip(text, pos)
    after = text[after_space : after_space + 1]
    if after == "." or not after:  # what _LIST_END matches
        return after_space + len(after)
    # Every phrase starts with t, T or <: only then can _FIELD match.
    return after_space if after in _PHRASE_STARTS and _FIELD.match(text, after_space) else None


def _read_goals(text: str, pos: int, _: ActionDecoder | None) -> tuple[tuple[Subtask, ...], int]:
    # An empty list is a bare period or the end of the text; a phrase here is read as the first
    # description (descriptions may contain phrases), not as the end of the list.
    empty = _LIST_END.match(text, pos)
    if empty is not None:
        return (), empty.end()
    subtasks: list[Subtask] = []
    while True:
        point = _POINT.search(text, pos)
        if point is None:
            where = _skip(text, pos)
            raise _error("subtasks", "expected a goal '<description> at [x, y]'", text, where)
        head = text[pos : point.start()].rstrip()
        if head[-2:].lower() != "at" or (len(head) > 2 and not head[-3].isspace()):
            raise _error("subtasks", "expected 'at' before the goal point", text, point.start())
        goal_point = _point(point, "subtasks", text)
        description = " ".join(head[:-2].split())
        if (problem := description_problem(description)) is not None:  # what Subtask checks
            detail = f"subtask description {problem}: {description!r}"
            raise _error("subtasks", detail, text, _skip(text, pos))
        subtasks.append(Subtask._from_checked(description, goal_point))
        pos = point.end()
        end = _list_end(text, pos)
        if end is not None:
            return tuple(subtasks), end
        separator = _GOAL_SEPARATOR.match(text, pos)
        if separator is None:
            where = _skip(text, pos)
            raise _error("subtasks", "expected ',', 'and' or '.' after the goal point", text, where)
        pos = separator.end()


def _read_actions(text: str, pos: int, decoder: ActionDecoder | None) -> tuple[_Rows, int]:
    opened = _OPEN.match(text, pos)
    if opened is None:
        raise _error("actions", "expected '[' to open the action list", text, _skip(text, pos))
    start = opened.end() - 1
    if (fast := _fast.json_rows(text, start)) is not None:
        return fast
    if (closed := _CLOSE.match(text, opened.end())) is not None:
        return (), closed.end()
    starts: list[int] = []
    numbers: list[list[float] | None] = []
    if _OPEN.match(text, opened.end()) is None:  # a flat list [v1, ..., vn] is one action
        starts.append(start)
        row, end = _row(text, start)
        numbers.append(row)
    else:
        end = opened.end()
        while True:
            starts.append(_skip(text, end))
            row, end = _row(text, end)
            numbers.append(row)
            after = _COMMA_OR_CLOSE.match(text, end)
            if after is None:
                raise _error("actions", "expected ',' or ']' after an action", text, _skip(text, end))
            end = after.end()
            if after.group(1) == "]":
                break
    if all(row is not None for row in numbers):
        rows = tuple(tuple(row) for row in numbers if row is not None)
        _check_numbers(rows, starts, text)
    else:
        rows = _decode([_read_elements(text, p)[0] for p in starts], starts, decoder, text)
    widths = [len(row) for row in rows]
    for i, width in enumerate(widths):
        if width != widths[0]:
            raise _error(
                "actions",
                f"action rows must all have the same length, actual lengths: {sorted(set(widths))}",
                text,
                starts[i],
            )
    return rows, end


def _row(text: str, pos: int) -> tuple[list[float] | None, int]:
    """One action: its numbers (``None`` if it holds tokens) and where it ends."""
    plain = _PLAIN_ROW.match(text, pos)  # fast path: float() checks what the class lets through
    if plain is not None:
        content = plain.group(1)
        try:
            return _floats(content) if content.strip() else [], plain.end()
        except ValueError:
            pass
    row = _NUMBER_ROW.match(text, pos)
    if row is None:
        return None, _read_elements(text, pos)[1]
    content = row.group(1)
    return _floats(content) if content else [], row.end()


def _floats(content: str) -> list[float]:
    # ``\s`` matches every str.isspace() character but float() strips fewer (not U+001C-U+001F):
    # strip() removes exactly what ``\s`` matched.
    return [float(v.strip()) for v in content.split(",")]


def _read_elements(text: str, pos: int) -> tuple[list[_Element], int]:
    """One ``[...]`` list of numbers and/or tokens (quoted or bare)."""
    opened = _OPEN.match(text, pos)
    if opened is None:
        where = _skip(text, pos)
        raise _error("actions", "expected '[' to open an action", text, where)
    pos = opened.end()
    elements: list[_Element] = []
    if (closed := _CLOSE.match(text, pos)) is not None:
        return elements, closed.end()
    while True:
        element = _ELEMENT.match(text, pos)
        if element is None:
            where = _skip(text, pos)
            raise _error("actions", "expected an action value or token", text, where)
        bare = element.group(3)
        value = bare if bare is not None else element.group(1) or element.group(2) or ""
        is_number = bare is not None and _NUMBER_FULL.match(bare) is not None
        elements.append((value, element.end() - len(value) - (bare is None), is_number))
        after = _COMMA_OR_CLOSE.match(text, element.end())
        if after is None:
            where = _skip(text, element.end())
            raise _error("actions", "expected ',' or ']' after an action value", text, where)
        if after.group(1) == "]":
            return elements, after.end()
        pos = after.end()


def _check_numbers(rows: _Rows, row_starts: list[int], text: str) -> None:
    if all(map(math.isfinite, chain.from_iterable(rows))):
        return
    for i, row in enumerate(rows):
        for j, value in enumerate(row):
            if not math.isfinite(value):
                raise _error(
                    "actions", f"actions[{i}][{j}] must be finite, actual value: {value}", text, row_starts[i]
                )


def _decode(rows: list[list[_Element]], starts: list[int], decoder: ActionDecoder | None, text: str) -> _Rows:
    if decoder is None:
        token, position, _ = next((e for row in rows for e in row if not e[2]), ("", starts[0], 0))
        raise _error(
            "actions",
            f"the actions are tokens ({token!r}); pass an action_decoder to decode them",
            text,
            position,
        )
    decoded: list[tuple[float, ...]] = []
    for row, start in zip(rows, starts, strict=True):
        bins: list[int] = []
        for token, position, _ in row:
            try:
                bins.append(decoder.bin_index(token))
            except PlanError as err:
                raise _error("actions", str(err), text, position) from None
        try:
            decoded.append(decoder.decode_bins(bins))
        except PlanError as err:
            raise _error("actions", str(err), text, start) from None
    return tuple(decoded)


_Reader = Callable[[str, int, ActionDecoder | None], tuple[object, int]]
_READERS: Final[dict[str, _Reader]] = {
    "depth": _read_depth,
    "depth_start": _read_depth_codes,
    "count": _read_count,
    "goals": _read_goals,
    "positions": _read_positions,
    "trajectory": _read_trajectory,
    "actions": _read_actions,
}
