"""Reading a structural id sequence back into a plan and action bins (the inverse of ``encode_plan``)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Final, Protocol

from progress_monitor import Plan, PlanError, Point, Subtask, format_plan
from spr_reference.model.errors import TokenizerError
from spr_reference.model.vocab import (
    ACT_BASE,
    AT,
    BOS,
    DEPTH_BASE,
    END,
    EOS,
    FIELD_BASE,
    FIELDS,
    N_ACTION_BINS,
    N_DEPTH,
    N_NUMBERS,
    NUM_BASE,
    ROW,
    action_sentence,
)

__all__ = ["Answer", "StructuralReader", "TextTokens"]


class TextTokens(Protocol):
    """What the reader needs of a tokenizer: its tokens and how text tokens read
    (:class:`~spr_reference.model.tokenizer.SPRTokenizer`)."""

    @property
    def tokens(self) -> tuple[str, ...]: ...
    def is_text(self, i: int) -> bool: ...
    def text_of(self, ids: Iterable[int]) -> str: ...


@dataclass(frozen=True, slots=True)
class Answer:
    """A decoded answer: the plan without actions, and the action bins (``None`` if absent)."""

    plan: Plan
    bins: tuple[tuple[int, ...], ...] | None

    @property
    def text(self) -> str:
        """The canonical answer text."""
        head = format_plan(self.plan) if self.plan.present else ""
        tail = action_sentence(self.bins) if self.bins is not None else ""
        return " ".join(part for part in (head, tail) if part)


class StructuralReader:
    """Reads a structural id sequence back into an :class:`Answer` (the inverse of encode_plan)."""

    def __init__(self, tok: TextTokens, ids: Sequence[int]) -> None:
        self.tok = tok
        self.ids = [int(i) for i in ids]
        self.pos = 1 if self.ids[:1] == [BOS] else 0

    def _fail(self, detail: str) -> TokenizerError:
        return TokenizerError(f"malformed answer tokens at position {self.pos}: {detail}")

    def _peek(self) -> int:
        return self.ids[self.pos] if self.pos < len(self.ids) else EOS

    def _take(self) -> int:
        value = self._peek()
        self.pos += 1
        return value

    def _number(self) -> int:
        i = self._take()
        if not NUM_BASE <= i < NUM_BASE + N_NUMBERS:
            raise self._fail(
                f"expected a number, found {self.tok.tokens[i] if 0 <= i < len(self.tok.tokens) else i!r}"
            )
        return i - NUM_BASE

    def _points(self) -> tuple[Point, ...]:
        points = []
        while self._peek() != END:
            points.append(Point(self._number(), self._number()))
        self.pos += 1
        return tuple(points)

    def read(self) -> Answer:
        fields: dict[str, Any] = {}
        bins = None
        last = -1
        while (i := self._take()) != EOS:
            if not FIELD_BASE <= i < NUM_BASE:
                raise self._fail(f"expected a field marker, found id {i}")
            name = FIELDS[i - FIELD_BASE]
            rank = PLAN_ORDER[name]
            if rank <= last:
                raise self._fail(f"field {name!r} out of order or repeated")
            last = rank
            if name == "depth":
                codes = []
                while (c := self._take()) != END:
                    if not DEPTH_BASE <= c < DEPTH_BASE + N_DEPTH:
                        raise self._fail("expected a depth code or <end>")
                    codes.append(c - DEPTH_BASE)
                fields["depth"] = tuple(codes)
            elif name == "count":
                fields["count"] = self._number()
            elif name == "goals":
                goals = []
                while self._peek() != END:
                    start = self.pos
                    while self.tok.is_text(self._peek()):
                        self.pos += 1
                    if self._take() != AT or self.pos - 1 == start:
                        raise self._fail("expected description tokens then <at>")
                    text = self.tok.text_of(self.ids[start : self.pos - 1])
                    goals.append((text, Point(self._number(), self._number())))
                self.pos += 1
                try:
                    fields["subtasks"] = tuple(Subtask(d, p) for d, p in goals)
                except PlanError as err:
                    raise self._fail(str(err)) from None
            elif name == "positions":
                fields["subtasks"] = tuple(Subtask(None, p) for p in self._points())
            elif name == "traj":
                fields["trajectory"] = self._points()
            else:
                rows: list[tuple[int, ...]] = []
                while (r := self._take()) != END:
                    if r != ROW:
                        raise self._fail("expected <row> or <end> in the actions")
                    row = []
                    while ACT_BASE <= self._peek() < ACT_BASE + N_ACTION_BINS:
                        row.append(self._take() - ACT_BASE)
                    rows.append(tuple(row))
                if len({len(r) for r in rows}) > 1:
                    raise self._fail("action rows must all have the same length")
                bins = tuple(rows)
        try:
            return Answer(Plan(**fields), bins)
        except PlanError as err:
            raise self._fail(str(err)) from None


PLAN_ORDER: Final = {"depth": 0, "count": 1, "goals": 2, "positions": 2, "traj": 3, "actions": 4}
