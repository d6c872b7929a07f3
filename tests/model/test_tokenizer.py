"""Tokenizer: exact round trips of canonical answers, unknown words, persistence, clear errors."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import Plan, Point, Subtask, format_plan, parse_plan
from spr_reference.model.errors import TokenizerError
from spr_reference.model.records import load_samples
from spr_reference.model.tokenizer import SPRTokenizer, action_sentence
from strategies import plans

from ._helpers import bare

TOK = SPRTokenizer.build(["pick up the black bowl", "place it on the plate,", "lift the red cube"])
BINS = st.integers(0, 8).flatmap(
    lambda w: st.lists(st.lists(st.integers(0, 254), min_size=w, max_size=w), max_size=9)
)


def _text(plan: Plan, bins: list[list[int]] | None) -> str:
    head = format_plan(bare(plan)) if bare(plan).present else ""
    return " ".join(p for p in (head, action_sentence(bins) if bins is not None else "") if p)


@settings(max_examples=300, deadline=None)
@given(plan=plans(), bins=st.none() | BINS)
def test_canonical_answers_round_trip_exactly(plan: Plan, bins: list[list[int]] | None) -> None:
    text = _text(plan, bins)
    if not text:
        return
    ids = TOK.encode(text)
    assert TOK.decode(ids) == text
    assert TOK.decode_answer(ids).plan == bare(plan)


def test_every_curated_target_round_trips(records_dir: Path) -> None:
    samples = load_samples(records_dir)
    tok = SPRTokenizer.build([s.instruction for s in samples])  # descriptions left out: spelled
    assert len(samples) > 50
    for s in samples:
        text = format_plan(s.plan)
        assert tok.decode(tok.encode(text)) == text
        assert parse_plan(text) == s.plan


@pytest.mark.parametrize(
    "description",
    ["zébra 日本 🙂", "cup. plate, (left)", "[x] and at", "andrew", "1.5 kg", "x" * 40, "▁weird ▁word"],
)
def test_unknown_words_are_spelled_not_lost(description: str) -> None:
    plan = Plan(count=1, subtasks=(Subtask(description, Point(1, 2)),))
    text = format_plan(plan)
    assert TOK.decode(TOK.encode(text)) == text


def test_known_words_are_one_token_each() -> None:
    ids = TOK.text_ids("pick up the black bowl")
    assert len(ids) == 5
    assert TOK.text_of(ids) == "pick up the black bowl"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("no phrase at all", "not an SPR answer"),
        ("The number of subtasks is  2.", "not in canonical form (first difference at character 26"),
        (format_plan(Plan(actions=((0.5, 0.1),))), "the actions must be written as <ACT_k> tokens"),
    ],
)
def test_other_text_is_rejected_with_the_reason(text: str, message: str) -> None:
    with pytest.raises(TokenizerError, match=re.escape(message)):
        TOK.encode(text)


def test_vocabulary_persists() -> None:
    again = SPRTokenizer.from_dict(TOK.to_dict())
    assert again.tokens == TOK.tokens
    with pytest.raises(TokenizerError, match="not an spr-tokenizer version 1"):
        SPRTokenizer.from_dict({"format": "other"})


def test_malformed_ids_raise() -> None:
    with pytest.raises(TokenizerError, match="expected a field marker"):
        TOK.decode([1, 20, 2])
    with pytest.raises(TokenizerError, match="token id must be in"):
        TOK.text_of([10**6])
