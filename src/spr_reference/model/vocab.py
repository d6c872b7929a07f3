"""The id layout of the SPR answer language (shared by the tokenizer, the reader and the grammar).

Fixed ids first: the specials ``<pad> <bos> <eos> <end> <at> <row>``, one marker per field, the
numbers ``0..255``, the depth codes ``<DEPTH_0..127>``, the action bins ``<ACT_0..254>``; then the
base text tokens (a bare word start, every printable ASCII character as a word start and as a
continuation, the 256 UTF-8 bytes) from :data:`TEXT_BASE`, then a tokenizer's learned words.

Example:
    >>> NUM_BASE + 255 < DEPTH_BASE < ACT_BASE < TEXT_BASE
    True
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

from progress_monitor import BIN_CENTERS, Plan, format_plan

__all__ = [
    "ACTIONS_PHRASE",
    "ACT_BASE",
    "AT",
    "BASE_TEXT",
    "BOS",
    "DEPTH_BASE",
    "END",
    "EOS",
    "FIELDS",
    "FIELD_BASE",
    "MAX_WORD_LENGTH",
    "NUM_BASE",
    "N_ACTION_BINS",
    "N_DEPTH",
    "N_NUMBERS",
    "PAD",
    "ROW",
    "SPECIALS",
    "TEXT_BASE",
    "action_sentence",
]

PAD, BOS, EOS, END, AT, ROW = range(6)
SPECIALS: Final = ("<pad>", "<bos>", "<eos>", "<end>", "<at>", "<row>")
FIELDS: Final = ("depth", "count", "goals", "positions", "traj", "actions")
FIELD_BASE: Final = len(SPECIALS)
NUM_BASE: Final = FIELD_BASE + len(FIELDS)
N_NUMBERS: Final = 256
DEPTH_BASE: Final = NUM_BASE + N_NUMBERS
N_DEPTH: Final = 128
ACT_BASE: Final = DEPTH_BASE + N_DEPTH
N_ACTION_BINS: Final = len(BIN_CENTERS)  # 255: bins 0..254
TEXT_BASE: Final = ACT_BASE + N_ACTION_BINS
MAX_WORD_LENGTH: Final = 24
"""Longest word learned as one token; longer words are spelled."""

_PRINTABLE: Final = tuple(chr(c) for c in range(0x21, 0x7F))
BASE_TEXT: Final = ("w:", *(f"w:{c}" for c in _PRINTABLE), *(f"c:{c}" for c in _PRINTABLE),
                     *(f"b:{b:02x}" for b in range(256)))  # fmt: skip


def _action_phrase() -> str:
    # Derived from the public formatter so the two can never drift apart.
    text = format_plan(Plan(actions=((0.0,),)))
    return text[: -len(" [[0.0]].")]


ACTIONS_PHRASE: Final = _action_phrase()


def action_sentence(bins: Sequence[Sequence[int]]) -> str:
    """The action sentence for a chunk of bin indices: ``... is [[<ACT_3>, <ACT_9>], ...].``

    Example:
        >>> action_sentence([[0, 254]]).endswith("is [[<ACT_0>, <ACT_254>]].")
        True
    """
    rows = ", ".join("[" + ", ".join(f"<ACT_{int(b)}>" for b in row) + "]" for row in bins)
    return f"{ACTIONS_PHRASE} [{rows}]."
