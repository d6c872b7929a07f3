"""The tokenizer of the SPR answer language: canonical answer text <-> a compact token sequence.

The model does not spell the answer character by character. It writes a *structural* sequence,
and :meth:`SPRTokenizer.decode` renders it as the canonical SPR text (``format_plan`` for depth,
count, subtasks and trajectory, then the action sentence with ``<ACT_k>`` tokens, the way
MolmoAct writes actions)::

    <bos> <count> 2 <goals> ▁pick ▁up ▁the ▁cube <at> 82 146 ▁lift ▁it <at> 90 40 <end>
    <traj> 128 68 92 109 <end> <actions> <row> <ACT_3> ... <ACT_254> <end> <eos>

Vocabulary (ids are fixed except the learned words at the end; the layout is
:mod:`spr_reference.model.vocab`, the reading of an id sequence :mod:`spr_reference.model.reading`):

- specials ``<pad> <bos> <eos> <end> <at> <row>`` and one marker per field;
- numbers ``0..255`` (coordinates and counts), depth codes ``<DEPTH_0..127>``, action bins
  ``<ACT_0..254>`` (the 255 bins of :data:`progress_monitor.BIN_CENTERS`);
- text: a bare word start, every printable ASCII character as a word start and as a
  continuation, the 256 UTF-8 bytes, and the whole words learned from the records.

Unknown words are never lost: a word that is not in the vocabulary is split into letter runs,
digit runs and single characters; a piece that is not in the vocabulary is spelled character by
character, and a character outside printable ASCII as its UTF-8 bytes. ``<unk>`` does not exist,
so ``decode(encode(text)) == text`` for every canonical answer. Generation only ever picks whole
learned words (see :mod:`spr_reference.model.grammar`).
"""

from __future__ import annotations

import json
import re
from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Any, Final

from progress_monitor import BIN_CENTERS, ActionDecoder, Plan, PlanError, parse_plan
from spr_reference.model.errors import TokenizerError
from spr_reference.model.reading import Answer, StructuralReader
from spr_reference.model.vocab import (
    ACT_BASE,
    AT,
    BASE_TEXT,
    BOS,
    DEPTH_BASE,
    END,
    EOS,
    FIELD_BASE,
    FIELDS,
    MAX_WORD_LENGTH,
    N_ACTION_BINS,
    N_DEPTH,
    N_NUMBERS,
    NUM_BASE,
    ROW,
    SPECIALS,
    TEXT_BASE,
    action_sentence,
)

__all__ = ["SPRTokenizer", "action_sentence", "token_to_bin"]

_PIECE: Final = re.compile(r"[A-Za-z]+|[0-9]+|.", re.DOTALL)
_BIN_OF_CENTER: Final = {center: b for b, center in enumerate(BIN_CENTERS)}
_ACT_TOKEN: Final = re.compile(r"<ACT_(\d{1,3})>\Z")


def token_to_bin(token: str) -> int:
    """The bin of an ``<ACT_k>`` token (the ``token_to_bin`` of :class:`progress_monitor.ActionDecoder`)."""
    match = _ACT_TOKEN.match(token)
    if match is None or int(match.group(1)) >= N_ACTION_BINS:
        raise LookupError(f"not an action token <ACT_0>..<ACT_{N_ACTION_BINS - 1}>")
    return int(match.group(1))


_TOKEN_DECODER: Final = ActionDecoder(token_to_bin=token_to_bin)


class SPRTokenizer:
    """Maps canonical SPR answers and instructions to token ids and back.

    Args:
        words: the learned whole words (without spaces), in id order.

    Example:
        >>> tok = SPRTokenizer.build(["pick up the cube"])
        >>> text = "The number of subtasks is 1. The subtask goals are: pick up the cube at [10, 20]."
        >>> tok.decode(tok.encode(text)) == text
        True
    """

    def __init__(self, words: Sequence[str] = ()) -> None:
        learned = [f"w:{w}" for w in words if f"w:{w}" not in BASE_TEXT]
        self.tokens: tuple[str, ...] = (
            *SPECIALS,
            *(f"<{f}>" for f in FIELDS),
            *(str(k) for k in range(N_NUMBERS)),
            *(f"<DEPTH_{k}>" for k in range(N_DEPTH)),
            *(f"<ACT_{k}>" for k in range(N_ACTION_BINS)),
            *BASE_TEXT,
            *learned,
        )
        self.words: tuple[str, ...] = tuple(t[2:] for t in learned)
        self._index = {t: i for i, t in enumerate(self.tokens)}
        if len(self._index) != len(self.tokens):
            raise TokenizerError("the learned words must be unique")

    @classmethod
    def build(cls, texts: Iterable[str], *, min_count: int = 1) -> SPRTokenizer:
        """A tokenizer whose learned words are those of ``texts`` seen at least ``min_count`` times.

        Args:
            texts: instructions and subtask descriptions (not whole answers).
            min_count: minimum number of occurrences for a word to become one token.
        """
        counts: Counter[str] = Counter(w for text in texts for w in text.split())
        words = sorted(w for w, n in counts.items() if n >= min_count and len(w) <= MAX_WORD_LENGTH)
        return cls(words)

    @property
    def vocab_size(self) -> int:
        """Number of token ids."""
        return len(self.tokens)

    def field_id(self, name: str) -> int:
        """The id of a field marker (``"count"``, ``"goals"``...)."""
        return FIELD_BASE + FIELDS.index(name)

    def word_id(self, word: str) -> int | None:
        """The id of a learned (or single-character) word token, or ``None``."""
        return self._index.get(f"w:{word}")

    # -- text (descriptions, instructions) ---------------------------------------------------
    def text_ids(self, text: str) -> list[int]:
        """Ids of a description or instruction; exact for single-spaced text, else space-normalised."""
        ids: list[int] = []
        for word in text.split():
            whole = self._index.get(f"w:{word}")
            if whole is not None:
                ids.append(whole)
                continue
            for i, piece in enumerate(_PIECE.findall(word)):
                known = self._index.get(("w:" if i == 0 else "c:") + piece)
                if known is not None:
                    ids.append(known)
                    continue
                for j, char in enumerate(piece):
                    start = i == 0 and j == 0
                    known = self._index.get(("w:" if start else "c:") + char)
                    if known is not None:
                        ids.append(known)
                        continue
                    if start:
                        ids.append(self._index["w:"])
                    ids.extend(self._index[f"b:{b:02x}"] for b in char.encode("utf-8"))
        return ids

    def text_of(self, ids: Iterable[int]) -> str:
        """The text of text-token ids (the inverse of :meth:`text_ids`)."""
        out = bytearray()
        for i in ids:
            token = self._token(i)
            kind, body = token[:2], token[2:]
            if kind == "w:":
                if out:
                    out += b" "
                out += body.encode("utf-8")
            elif kind == "c:":
                out += body.encode("utf-8")
            elif kind == "b:":
                out.append(int(body, 16))
            else:
                raise TokenizerError(f"token {i} ({token!r}) is not a text token")
        return out.decode("utf-8", errors="replace")

    def is_text(self, i: int) -> bool:
        """Whether ``i`` is a text token (word start, continuation or byte)."""
        return TEXT_BASE <= i < len(self.tokens)

    def starts_word(self, i: int) -> bool:
        """Whether ``i`` is a text token that starts a new word."""
        return self.is_text(i) and self.tokens[i].startswith("w:")

    def _token(self, i: int) -> str:
        if not 0 <= i < len(self.tokens):
            raise TokenizerError(f"token id must be in [0, {len(self.tokens) - 1}], actual value: {i}")
        return self.tokens[i]

    # -- answers ------------------------------------------------------------------------------
    def encode_plan(self, plan: Plan, bins: Sequence[Sequence[int]] | None = None) -> list[int]:
        """Ids of an answer given as a plan (its ``actions`` ignored) and optional action bins."""
        ids = [BOS]
        if plan.depth is not None:
            ids += [self.field_id("depth"), *(DEPTH_BASE + c for c in plan.depth), END]
        if plan.count is not None:
            ids += [self.field_id("count"), NUM_BASE + plan.count]
        if plan.subtasks is not None:
            if plan.subtasks and plan.subtasks[0].description is not None:
                ids.append(self.field_id("goals"))
                for s in plan.subtasks:
                    ids += [
                        *self.text_ids(s.description or ""),
                        AT,
                        NUM_BASE + s.point.x,
                        NUM_BASE + s.point.y,
                    ]
            else:
                ids.append(self.field_id("positions"))
                for s in plan.subtasks:
                    ids += [NUM_BASE + s.point.x, NUM_BASE + s.point.y]
            ids.append(END)
        if plan.trajectory is not None:
            ids.append(self.field_id("traj"))
            for p in plan.trajectory:
                ids += [NUM_BASE + p.x, NUM_BASE + p.y]
            ids.append(END)
        if bins is not None:
            ids.append(self.field_id("actions"))
            for row in bins:
                ids.append(ROW)
                for b in row:
                    if not 0 <= int(b) < N_ACTION_BINS:
                        raise TokenizerError(
                            f"an action bin must be in [0, {N_ACTION_BINS - 1}], actual value: {b}"
                        )
                    ids.append(ACT_BASE + int(b))
            ids.append(END)
        ids.append(EOS)
        return ids

    def encode(self, text: str) -> list[int]:
        """Ids of a canonical answer text; raises :class:`TokenizerError` for any other text."""
        try:
            plan = parse_plan(text, strict=True, action_decoder=_TOKEN_DECODER)
        except PlanError as err:
            raise TokenizerError(f"not an SPR answer: {err}") from None
        bins = None
        if plan.actions is not None:
            try:
                bins = [[_BIN_OF_CENTER[v] for v in row] for row in plan.actions]
            except KeyError:
                raise TokenizerError("the actions must be written as <ACT_k> tokens, not numbers") from None
        bare = Plan(count=plan.count, subtasks=plan.subtasks, trajectory=plan.trajectory, depth=plan.depth)
        ids = self.encode_plan(bare, bins)
        back = self.decode(ids)
        if back != text:
            at = next(
                (i for i, (a, b) in enumerate(zip(text, back, strict=False)) if a != b),
                min(len(text), len(back)),
            )
            raise TokenizerError(
                f"the text is not in canonical form (first difference at character {at}: "
                f"{text[at : at + 30]!r} should read {back[at : at + 30]!r})"
            )
        return ids

    def decode_answer(self, ids: Sequence[int]) -> Answer:
        """The plan and action bins of an id sequence (``<bos>`` optional; stops at ``<eos>``)."""
        return StructuralReader(self, ids).read()

    def decode(self, ids: Sequence[int]) -> str:
        """The canonical answer text of an id sequence."""
        return self.decode_answer(ids).text

    # -- persistence --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description; :meth:`from_dict` inverts it."""
        return {"format": "spr-tokenizer", "version": 1, "words": list(self.words)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SPRTokenizer:
        """A tokenizer from :meth:`to_dict` output; raises :class:`TokenizerError` if malformed."""
        if not isinstance(data, dict) or data.get("format") != "spr-tokenizer" or data.get("version") != 1:
            raise TokenizerError(f"not an spr-tokenizer version 1 description: {str(data)[:80]!r}")
        words = data.get("words")
        if not isinstance(words, list) or not all(isinstance(w, str) for w in words):
            raise TokenizerError("the tokenizer's 'words' must be a list of strings")
        return cls(words)

    def to_json(self) -> str:
        """The tokenizer as JSON text."""
        return json.dumps(self.to_dict(), ensure_ascii=False)
