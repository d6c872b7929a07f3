"""The parser's fast paths read exactly what the general readers read, and report the same problems.

Each fast path (depth codes by string methods, action rows and point lists by ``json``, phrase
checks only where ``the`` is written and outside the values read, plans built without a second
validation) is compared with the reader it stands in front of, on texts near valid answers and
on fragment soups: same plan (bit for bit: ``-0.0`` stays ``-0.0``), same problems, same error.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import fields
from typing import Any

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import progress_monitor._fast_readers as fast_readers
import progress_monitor._parser as parser
from progress_monitor import Plan, PlanParseError, Point, Subtask, format_plan, parse_plan
from progress_monitor._parser import parse_for_monitor
from strategies import FRAGMENTS, answer_texts, plans

_OLD_DEPTH = re.compile(r"(?:<DEPTH_\d{1,4}>)*<DEPTH_END>")


def _reference_depth_codes(text: str, pos: int, _: object) -> tuple[tuple[int, ...], int]:
    """The depth reader before its fast path: a regex for the canonical form, then token by token."""
    canonical = _OLD_DEPTH.match(text, pos)
    if canonical is not None:
        end = canonical.end()
        inner = text[pos + 7 : end - 12]
        codes = tuple(map(int, inner.split("><DEPTH_"))) if end - pos > 11 else ()
        if not codes or max(codes) <= parser.DEPTH_MAX:
            return codes, end
    return parser._read_depth_tokens(text, pos)


def _reference_near_fields(
    pattern: re.Pattern[str], text: str, spans: list[tuple[int, int]]
) -> Iterator[re.Match[str]]:
    """Every phrase-like match of the whole text, without the ones inside a value read."""
    for match in pattern.finditer(text):
        if not any(start <= match.start() < end for start, end in spans):
            yield match


def _validated(values: dict[str, object], problems: tuple[str, ...]) -> Plan:
    return Plan(**values, problems=problems)  # type: ignore[arg-type]


def _without_fast_paths(patch: pytest.MonkeyPatch) -> None:
    patch.setattr(fast_readers, "json_rows", lambda text, start: None)
    patch.setattr(fast_readers, "json_points", lambda text, start: None)
    patch.setattr(fast_readers, "depth_codes", lambda text, pos: None)
    patch.setattr(fast_readers, "near_fields", _reference_near_fields)
    patch.setattr(parser, "_read_depth_codes", _reference_depth_codes)
    patch.setitem(parser._READERS, "depth_start", _reference_depth_codes)
    patch.setattr(
        Plan, "_from_checked", classmethod(lambda cls, values, problems: _validated(values, problems))
    )


def _outcome(text: Any, strict: bool) -> tuple[object, ...]:
    """Everything a caller can see of one parse, floats by their repr (so the sign of zero counts)."""
    try:
        plan = parse_plan(text, strict=strict)
    except PlanParseError as err:
        return ("error", str(err), err.field, err.position)
    monitored = parse_for_monitor(text, strict=strict)
    return ("plan", repr(plan), plan.problems, repr(monitored))


def _same_as_the_general_readers(text: str) -> None:
    fast = [_outcome(text, strict) for strict in (True, False)]
    with pytest.MonkeyPatch.context() as patch:
        _without_fast_paths(patch)
        slow = [_outcome(text, strict) for strict in (True, False)]
    assert fast == slow


_VALUES = ("0", "-0", "1", "1.5", "-2e3", "1E+2", "007", ".5", "+1", "1.", "nan", "Infinity", "1e999",
           "true", "null", '"a"', "'ä'", "ÄĢ", "١", "[1]")  # fmt: skip
_DEPTH_PIECES = ("<DEPTH_0>", "<DEPTH_127>", "<DEPTH_128>", "<DEPTH_0007>", "<DEPTH_00007>", "<DEPTH_>",
                 "<DEPTH_٣>", "<depth_3>", " ", "<DEPTH_END>", "<DEPTH_", ">")  # fmt: skip
_MORE = ("The number of subtasks in the scene is 3. ", "the THE tHe ", "İ", "The depth", " map of it is ",
         "the action that the robot should take next is ", "at [1, 2]")  # fmt: skip
_JSON_VALUES = ("0", "-0", "1", "1.5", "-2e3", "1E+2", "1e999", "Infinity", "-Infinity", "NaN")
_ROWS = st.integers(0, 4).flatmap(  # mostly rows of one width of JSON numbers, sometimes anything
    lambda width: st.lists(
        st.lists(st.sampled_from(_JSON_VALUES), min_size=width, max_size=width)
        | st.lists(st.sampled_from(_VALUES), max_size=4),
        max_size=4,
    )
)
_SPACES = st.sampled_from(["", " ", " ", "  ", "\n", "\u00a0"])


@st.composite
def _action_texts(draw: st.DrawFn) -> str:
    rows = draw(_ROWS)
    sep = draw(_SPACES)
    body = f",{sep}".join("[" + f",{sep}".join(row) + "]" for row in rows)
    if draw(st.integers(0, 3)):
        body = "[" + sep + body + sep + "]"
    tail = draw(st.sampled_from(["", ".", "]", "]].", " The number of subtasks is 1."]))
    return f"The action that the robot should take is {body}{tail}"


@st.composite
def _point_texts(draw: st.DrawFn) -> str:
    coords = st.sampled_from(["0", "255", "256", "-1", "-0", "007", "1.5", "١", "99999999999", "true"])
    pair = st.lists(coords, min_size=2, max_size=2) | st.lists(coords, min_size=1, max_size=3)
    pairs = draw(st.lists(pair, max_size=6))
    sep = draw(_SPACES)
    body = "[" + f",{sep}".join("[" + f",{sep}".join(p) + "]" for p in pairs) + "]"
    phrase = draw(
        st.sampled_from(["The trajectory of the end effector is ", "The positions of subtask goals are "])
    )
    return phrase + body + draw(st.sampled_from(["", ".", "]", " and more"]))


@st.composite
def _depth_texts(draw: st.DrawFn) -> str:
    pieces = st.sampled_from(_DEPTH_PIECES)
    body = "".join(draw(st.lists(pieces, max_size=12)))
    return draw(st.sampled_from(["", "The depth map of the first image is "])) + "<DEPTH_START>" + body


_PHRASES = st.lists(st.sampled_from((*FRAGMENTS, *_MORE)), max_size=25).map("".join)


@settings(max_examples=300, deadline=None)
@given(st.one_of(answer_texts(), _action_texts(), _point_texts(), _depth_texts(), _PHRASES))
@example("The action that the robot should take is [[-0, 1]].")
@example("The action that the robot should take is [[1e308, 1e308]].")
@example("The trajectory of the end effector is [[007, 1]].")
@example("The trajectory of the end effector is [[256, 0], [-1, 2]].")
@example("The positions of subtask goals are [[1, 2, 3]].")
@example("<DEPTH_START><DEPTH_٣><DEPTH_END>")
@example("İ The trajectory of the end effector is thought to be here")
@example("The number of subtasks is 2. the depth map is unknown.")  # right after a value read
@example("The number of subtasks is 2the number of subtasks is 3")
@example("<DEPTH_START><DEPTH_1><DEPTH_END>The number of subtasks in view are two")
@example("The subtask goals are: pick up the bowl at [1, 2], the number of subtasks is at [3, 4].")
def test_fast_paths_read_as_the_general_readers(text: str) -> None:
    _same_as_the_general_readers(text)


@settings(max_examples=100, deadline=None)
@given(plans(min_fields=1))
def test_canonical_answers_read_as_the_general_readers(plan: Plan) -> None:
    _same_as_the_general_readers(format_plan(plan))


@settings(max_examples=300, deadline=None)
@given(st.one_of(answer_texts(), _action_texts(), _point_texts(), _depth_texts(), _PHRASES))
def test_every_parsed_plan_passes_plan_validation_unchanged(text: str) -> None:
    for strict in (True, False):
        try:
            plan = parse_plan(text, strict=strict)
        except PlanParseError:
            continue
        values = {f.name: getattr(plan, f.name) for f in fields(Plan)}
        again = Plan(**values)
        assert again == plan and again.problems == plan.problems
        assert repr(again.actions) == repr(plan.actions)
        assert all(type(s) is Subtask and type(s.point) is Point for s in plan.subtasks or ())
        assert all(type(p) is Point and type(p.x) is int for p in plan.trajectory or ())
        assert all(type(v) is float and math.isfinite(v) for row in plan.actions or () for v in row)


def test_from_checked_sets_every_field() -> None:
    names = {f.name for f in fields(Plan)}
    plan = Plan._from_checked({"count": 1}, ("p",))
    assert {name: getattr(plan, name) for name in names} == {
        **dict.fromkeys(names),
        "count": 1,
        "problems": ("p",),
    }
