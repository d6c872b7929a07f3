"""The answer grammar: which token may come next, for constrained decoding and for training.

An :class:`AnswerSpec` fixes the shape of a model's answers (which fields, how many depth codes,
the count range, trajectory length, action chunk). A :class:`GrammarState` walks a token
sequence and, at every position, gives the mask of allowed next tokens. Decoding picks the best
allowed token, so every finished answer is well formed and reads back with
``parse_plan(strict=True)``:

- fields come in the spec's order; a field marker, ``<row>``, ``<end>`` and ``<eos>`` are always
  forced (one allowed token), so the decoder feeds them without asking the network;
- a count is in ``0..max_count``; with ``tie_count`` the number of subtasks equals the count
  (a count of 0 writes the empty points-only list, as ``format_plan`` does);
- a description is 1 to ``max_description_words`` whole learned words; its first word passes
  :func:`progress_monitor.description_problem` and no word holds ``[`` or ``]``, so no
  description can read as a point or start with a list separator;
- a trajectory has 1 to ``max_trajectory`` points; an action chunk exactly ``chunk`` rows of
  ``action_dims`` bins.

Each state also has a *slot* id (what is being predicted and its index: ``x`` of trajectory point
2, action dimension 5...), which the network adds to its input embedding.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

import torch
from pydantic import BaseModel, ConfigDict, Field

from progress_monitor import description_problem
from spr_reference.model.errors import TokenizerError
from spr_reference.model.tokenizer import SPRTokenizer
from spr_reference.model.vocab import (
    ACT_BASE,
    AT,
    BOS,
    DEPTH_BASE,
    END,
    EOS,
    N_ACTION_BINS,
    NUM_BASE,
    ROW,
    TEXT_BASE,
)

__all__ = ["N_SLOTS", "AnswerSpec", "Grammar", "GrammarState", "TokenSet"]

(FIELD, DEPTH, COUNT, DESC, GX, GY, AFTER_GOAL, PX, PY, AFTER_POS, TX, TY, AFTER_TRAJ, ROWK, ACT,
 DONE) = range(16)  # fmt: skip
_INDEXES: Final = 16
N_SLOTS: Final = 16 * _INDEXES
"""Number of slot ids (kind x index)."""


class AnswerSpec(BaseModel):
    """The shape of the answers a model writes.

    Example:
        >>> AnswerSpec(subtasks="positions").fields()
        ('count', 'positions', 'traj', 'actions')
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    depth_tokens: int = Field(0, ge=0, le=256, description="depth codes per answer; 0: no depth field")
    count: bool = True
    subtasks: Literal["goals", "positions", "none"] = "goals"
    tie_count: bool = True
    max_count: int = Field(8, ge=0, le=64)
    max_subtasks: int = Field(8, ge=1, le=64)
    max_description_words: int = Field(12, ge=1, le=12)
    trajectory: bool = True
    max_trajectory: int = Field(5, ge=1, le=32)
    chunk: int = Field(8, ge=0, le=32, description="action rows per answer; 0: no action field")
    action_dims: int = Field(7, ge=1, le=16)

    def fields(self) -> tuple[str, ...]:
        """The field markers, in order (``goals`` may become ``positions`` for a count of 0)."""
        out = ["depth"] if self.depth_tokens else []
        out += ["count"] if self.count else []
        out += [self.subtasks] if self.subtasks != "none" else []
        out += ["traj"] if self.trajectory else []
        out += ["actions"] if self.chunk else []
        return tuple(out)

    def max_length(self) -> int:
        """The longest answer, in tokens (``<bos>`` and ``<eos>`` included)."""
        n = 2 + (2 + self.depth_tokens if self.depth_tokens else 0) + (2 if self.count else 0)
        most = self.max_count if self.tied else self.max_subtasks
        if self.subtasks == "goals":
            n += 2 + most * (self.max_description_words + 3)
        elif self.subtasks == "positions":
            n += 2 + 2 * most
        n += 2 + 2 * self.max_trajectory if self.trajectory else 0
        return n + (2 + self.chunk * (self.action_dims + 1) if self.chunk else 0)

    @property
    def tied(self) -> bool:
        """Whether the number of subtasks is the count."""
        return self.tie_count and self.count and self.subtasks != "none"


@dataclass(frozen=True, eq=False)
class TokenSet:
    """The tokens allowed at one grammar position, in the forms decoding and checking use.

    Attributes:
        mask: boolean mask over the vocabulary.
        blocked: its negation (to mask logits with ``masked_fill``).
        span: ``(start, stop)`` when the tokens are one contiguous id range, else ``None``.
        forced: the one token when it is forced (fed without asking the network), else ``None``.
        members: the token ids.

    Example:
        >>> TokenSet.of(torch.tensor([False, True, True])).span
        (1, 3)
    """

    mask: torch.Tensor
    blocked: torch.Tensor
    span: tuple[int, int] | None
    forced: int | None
    members: frozenset[int]

    @classmethod
    def of(cls, mask: torch.Tensor, *, choice: bool = False) -> TokenSet:
        """The set of a mask; with ``choice`` the position is a choice even for one token."""
        ids = mask.nonzero().flatten().tolist()
        span = (ids[0], ids[-1] + 1) if ids and ids[-1] - ids[0] + 1 == len(ids) else None
        forced = ids[0] if len(ids) == 1 and not choice else None
        return cls(mask, ~mask, span, forced, frozenset(ids))


class Grammar:
    """The masks of one (tokenizer, spec) pair; :meth:`start` begins a walk.

    Example:
        >>> grammar = Grammar(SPRTokenizer.build(["lift the cube"]), AnswerSpec())
        >>> state = grammar.start()
        >>> state.forced() == grammar.tok.field_id("count")
        True
    """

    def __init__(self, tok: SPRTokenizer, spec: AnswerSpec) -> None:
        self.tok = tok
        self.spec = spec
        self.fields = spec.fields()
        size = tok.vocab_size

        def span(start: int, stop: int) -> torch.Tensor:
            mask = torch.zeros(size, dtype=torch.bool)
            mask[start:stop] = True
            return mask

        self.numbers = span(NUM_BASE, NUM_BASE + 256)
        self.counts = span(NUM_BASE, NUM_BASE + spec.max_count + 1)
        self.depth = span(DEPTH_BASE, DEPTH_BASE + 128)
        self.actions = span(ACT_BASE, ACT_BASE + N_ACTION_BINS)
        first = torch.zeros(size, dtype=torch.bool)
        word = torch.zeros(size, dtype=torch.bool)
        for i in range(TEXT_BASE, size):
            token = tok.tokens[i]
            if not token.startswith("w:") or len(token) == 2:
                continue
            text = token[2:]
            if len(text) == 1 and not text.isalnum():
                continue
            if "[" in text or "]" in text:
                continue
            word[i] = True
            first[i] = description_problem(text) is None
        self.first_words = first
        self.words = word
        self.words_or_at = word.clone()
        self.words_or_at[AT] = True
        self._single: dict[int, TokenSet] = {}
        # The allowed sets of every grammar position, built once (decoding asks at every token).
        self.sets: Final = {
            "numbers": TokenSet.of(self.numbers, choice=True),
            "counts": TokenSet.of(self.counts, choice=True),
            "depth": TokenSet.of(self.depth, choice=True),
            "actions": TokenSet.of(self.actions, choice=True),
            "first_words": TokenSet.of(first),
            "words_or_at": TokenSet.of(self.words_or_at),
            "first_words_or_end": TokenSet.of(first | self.single(END)),
            "numbers_or_end": TokenSet.of(self.numbers | self.single(END)),
        }

    def single(self, token: int) -> torch.Tensor:
        """The mask allowing only ``token``."""
        return self.single_set(token).mask

    def single_set(self, token: int) -> TokenSet:
        """The set holding only ``token`` (forced)."""
        allowed = self._single.get(token)
        if allowed is None:
            mask = torch.zeros(self.tok.vocab_size, dtype=torch.bool)
            mask[token] = True
            allowed = self._single[token] = TokenSet.of(mask)
        return allowed

    def start(self) -> GrammarState:
        """The state after ``<bos>``."""
        return GrammarState(self)

    def walk(self, ids: list[int]) -> tuple[list[int], list[bool]]:
        """Slot ids of each input position of a full sequence (``<bos>`` .. ``<eos>``), and whether
        the token that follows each position is a real choice (not forced); checks the spec.

        Descriptions may hold spelled (unknown or over-long) words here: a target may use any
        text token, even though generation only writes whole learned words.

        Raises:
            TokenizerError: the sequence does not follow the spec; the message names the position.
        """
        if ids[:1] != [BOS] or ids[-1:] != [EOS]:
            raise TokenizerError("a training sequence must start with <bos> and end with <eos>")
        state = self.start()
        slots, choice = [], []
        for pos, token in enumerate(ids[1:], start=1):
            slots.append(state.slot())
            choice.append(state.forced() is None)
            state.feed(token, pos, lenient_text=True)
        return slots, choice


@dataclass(slots=True)
class GrammarState:
    """A position in an answer being written; mutable, one per decode."""

    grammar: Grammar
    kind: int = FIELD
    field: int = 0
    count: int = 0
    n: int = 0  # goals / points / rows done in the current field
    words: int = 0
    col: int = 0
    depth: int = 0

    def _field_marker(self) -> int:
        g = self.grammar
        if self.field >= len(g.fields):
            return EOS
        name = g.fields[self.field]
        if name == "goals" and g.spec.tied and self.count == 0:
            name = "positions"
        return g.tok.field_id(name)

    def _can_more(self, limit: int) -> bool:
        return self.n < (self.count if self.grammar.spec.tied else limit)

    def _can_end(self, minimum: int) -> bool:
        return self.n == self.count if self.grammar.spec.tied else self.n >= minimum

    def allowed(self) -> TokenSet:
        """The tokens allowed next (shared: do not modify its tensors)."""
        g, k = self.grammar, self.kind
        sets = g.sets
        if k == FIELD:
            return g.single_set(self._field_marker())
        if k == DEPTH:
            return sets["depth"] if self.depth < g.spec.depth_tokens else g.single_set(END)
        if k == COUNT:
            return sets["counts"]
        if k in (GX, GY, PX, PY, TX, TY):
            return sets["numbers"]
        if k == DESC:
            return sets["words_or_at"] if self.words < g.spec.max_description_words else g.single_set(AT)
        if k == AFTER_GOAL:
            more, end = self._can_more(g.spec.max_subtasks), self._can_end(1)
            if more and end:
                return sets["first_words_or_end"]
            return sets["first_words"] if more else g.single_set(END)
        if k in (AFTER_POS, AFTER_TRAJ):
            traj = k == AFTER_TRAJ
            more = self.n < g.spec.max_trajectory if traj else self._can_more(g.spec.max_subtasks)
            end = self.n >= 1 if traj else self._can_end(0)
            if more and end:
                return sets["numbers_or_end"]
            return sets["numbers"] if more else g.single_set(END)
        if k == ROWK:
            return g.single_set(ROW if self.n < g.spec.chunk else END)
        if k == ACT:
            return sets["actions"]
        raise TokenizerError("the answer is complete: nothing may follow <eos>")

    def mask(self) -> torch.Tensor:
        """Boolean mask over the vocabulary of the tokens allowed next (shared: do not modify it)."""
        return self.allowed().mask

    def forced(self) -> int | None:
        """The only allowed next token, or ``None`` when there is a choice."""
        return None if self.kind == DONE else self.allowed().forced

    def slot(self) -> int:
        """The slot id of the token predicted next."""
        k = self.kind
        if k == DESC:
            index = self.words
        elif k == ACT:
            index = self.col
        else:
            index = self.depth // 8 if k == DEPTH else self.n
        return k * _INDEXES + min(index, _INDEXES - 1)

    def feed(self, token: int, position: int | None = None, *, lenient_text: bool = False) -> None:
        """Advance past ``token``; raises :class:`TokenizerError` if the grammar forbids it.

        With ``lenient_text``, any text token is accepted inside a description (and any
        word-start token where a description begins).
        """
        tok = self.grammar.tok
        if lenient_text and (
            (self.kind == DESC and tok.is_text(token))
            or (
                self.kind == AFTER_GOAL
                and tok.starts_word(token)
                and self._can_more(self.grammar.spec.max_subtasks)
            )
        ):
            if self.kind == AFTER_GOAL:
                self.kind, self.words = DESC, 1
            elif tok.starts_word(token):
                self.words += 1
            return
        if self.kind == DONE or token not in self.allowed().members:
            where = "" if position is None else f" at position {position}"
            name = self.grammar.tok.tokens[token] if 0 <= token < self.grammar.tok.vocab_size else token
            raise TokenizerError(
                f"token {name!r}{where} does not follow the answer spec {self.grammar.spec!r}"
            )
        k = self.kind
        if k == FIELD:
            if token == EOS:
                self.kind = DONE
                return
            name = self.grammar.tok.tokens[token][1:-1]
            self.field += 1
            self.n = 0
            self.kind = {"depth": DEPTH, "count": COUNT, "goals": AFTER_GOAL, "positions": AFTER_POS,
                         "traj": AFTER_TRAJ, "actions": ROWK}[name]  # fmt: skip
        elif k == DEPTH:
            if token == END:
                self.kind = FIELD
            else:
                self.depth += 1
        elif k == COUNT:
            self.count = token - NUM_BASE
            self.kind = FIELD
        elif k == AFTER_GOAL:
            if token == END:
                self.kind = FIELD
            else:
                self.kind, self.words = DESC, 1
        elif k == DESC:
            if token == AT:
                self.kind = GX
            else:
                self.words += 1
        elif k in (GX, PX, TX):
            self.kind += 1
        elif k in (GY, PY, TY):
            self.n += 1
            self.kind += 1
        elif k in (AFTER_POS, AFTER_TRAJ):
            self.kind = FIELD if token == END else self.kind - 1  # the x was just read
        elif k == ROWK:
            if token == END:
                self.kind = FIELD
            else:
                self.kind, self.col = ACT, 0
        elif k == ACT:
            self.col += 1
            if self.col == self.grammar.spec.action_dims:
                self.n += 1
                self.kind = ROWK
