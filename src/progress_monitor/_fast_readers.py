"""Fast paths of the parser's readers, for the text ``format_plan`` writes and models copy.

Each reads a subset of what its reader in :mod:`progress_monitor._parser` reads, to the same value
and end position, with string methods and the C ``json`` scanner instead of Python-level regex
loops; it returns ``None`` for anything else and the reader takes over (and reports problems
with their positions). ``tests/test_parser_fast_paths.py`` checks every parse against the
readers with the fast paths off.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator
from itertools import chain
from typing import Final

from progress_monitor._plan import COORD_MAX, DEPTH_MAX, Point

__all__ = ["depth_codes", "json_points", "json_rows", "near_fields"]

_DEPTH_CODES: Final = {str(code): code for code in range(DEPTH_MAX + 1)}
_JSON: Final = json.JSONDecoder()
_JSON_FLOATS: Final = json.JSONDecoder(parse_int=float)  # float("-0") is -0.0, as the row readers give


def depth_codes(text: str, pos: int) -> tuple[tuple[int, ...], int] | None:
    """``<DEPTH_k>`` tokens (k: 1 to 4 digits, at most 127) up to ``<DEPTH_END>``, from ``pos``.

    The language of the regex ``(?:<DEPTH_\\d{1,4}>)*<DEPTH_END>`` (``\\d`` is ``str.isdecimal``),
    read with string methods, which are several times faster here than the regex engine.
    """
    end = text.find("<DEPTH_END>", pos)
    if end == pos:
        return (), end + 11
    if end > pos and text.startswith("<DEPTH_", pos) and text[end - 1] == ">":
        digits = text[pos + 7 : end - 1].split("><DEPTH_")
        try:  # "0" .. "127" as format_plan writes them: one dict lookup each
            return tuple(map(_DEPTH_CODES.__getitem__, digits)), end + 11
        except KeyError:
            pass
        if "" not in digits and max(map(len, digits)) <= 4 and "".join(digits).isdecimal():
            codes = tuple(map(int, digits))
            if max(codes) <= DEPTH_MAX:
                return codes, end + 11
    return None


def json_points(text: str, start: int) -> tuple[tuple[Point, ...], int] | None:
    """Fast path: a JSON list of ``[x, y]`` integer pairs in range, read at ``text[start]``.

    JSON's integers and spaces are a subset of those of the parser's ``_POINT_LIST``, so a list
    this accepts is one the regex reads alike, to the same end; anything else gives ``None``.
    """
    try:
        value, end = _JSON.raw_decode(text, start)
    except (ValueError, RecursionError):  # or brackets nested deeper than the C scanner goes
        return None
    if type(value) is not list or set(map(type, value)) - {list} or set(map(len, value)) - {2}:
        return None
    numbers = list(chain.from_iterable(value))
    if set(map(type, numbers)) - {int} or (numbers and (min(numbers) < 0 or max(numbers) > COORD_MAX)):
        return None
    return tuple([Point(x, y) for x, y in value]), end


def json_rows(text: str, start: int) -> tuple[tuple[tuple[float, ...], ...], int] | None:
    """Fast path: a JSON list of equal-width rows of finite numbers, read at ``text[start]``.

    JSON numbers are a subset of what the row readers take, and ``float`` reads both alike, so
    a list this accepts reads the same the slow way; anything else (tokens, other spacing or
    number forms, ragged rows, non-finite values) gives ``None`` and the readers below report it.
    A sum that overflows only sends finite values the slow way.
    """
    try:
        value, end = _JSON_FLOATS.raw_decode(text, start)
    except (ValueError, RecursionError):  # not JSON, a number JSON cannot read, or nested too deep
        return None
    if type(value) is not list:
        return None
    if not value:  # [] : no actions
        return (), end
    if set(map(type, value)) != {list}:
        return None
    rows = tuple(map(tuple, value))
    widths = set(map(len, rows))
    values = list(chain.from_iterable(rows))
    if len(widths) > 1 or set(map(type, values)) - {float} or not math.isfinite(sum(values)):
        return None
    return rows, end


def near_fields(pattern: re.Pattern[str], text: str, spans: list[tuple[int, int]]) -> Iterator[re.Match[str]]:
    """The matches of ``pattern.finditer(text)`` (the parser's ``_NEAR_FIELD``) that start outside
    every span, found faster.

    ``spans`` are the (phrase start, value end) of the fields read, in order and disjoint. A match
    starts with ``t`` or ``T`` and then ``he`` in any case: exactly where ``text.lower()`` holds
    ``the`` (``str.lower`` and the pattern's ignore-case agree on these letters; the positions line
    up unless a character lowers to two, as ``İ`` does), so only those places are tried. A span's
    inside is skipped: no match starting there reaches past the span's end (a match holds no
    ``.``, ``,``, ``[`` or ``]``, and every value read ends at a bracket, a digit, a period or the
    next phrase), so finditer's matches after the span are the same either way.
    """
    lower = text.lower()
    if len(lower) != len(text):
        yield from (m for m in pattern.finditer(text) if not any(s <= m.start() < e for s, e in spans))
        return
    match, find = pattern.match, lower.find
    bounds = iter(spans)
    start, end = next(bounds, (len(text), len(text)))
    pos = 0
    while (at := find("the", pos)) >= 0:
        while end <= at:
            start, end = next(bounds, (len(text), len(text)))
        if start <= at:  # inside a span
            pos = end
            continue
        near = match(text, at)
        if near is None:
            pos = at + 1
        else:
            yield near
            pos = near.end()
