"""Draft-and-verify decoding gives the one-call-per-choice decoder's answers, bit for bit.

Whatever the draft (right, wrong, right up to a position, empty, longer than the answer, off the
grammar), :func:`draft_decode` must return what :func:`decode_answer` returns: equal ids and an
equal count probability, on the shipped checkpoints and on random networks.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from spr_reference.model.checkpoint import load_checkpoint
from spr_reference.model.decoding import _Blocks, decode_answer
from spr_reference.model.drafting import (
    DraftStats,
    _advance,
    _Guesser,
    draft_decode,
    draft_guesses,
)
from spr_reference.model.grammar import ACT, AnswerSpec, Grammar
from spr_reference.model.network import SPRNet, resize_uint8
from spr_reference.model.policy import pretrained_path
from spr_reference.model.vocab import ACT_BASE, BOS, END, EOS, ROW

from ._helpers import TINY
from .test_decoding import SPECS, TOK, _net, _query
from .test_fast_decoding import INSTRUCTIONS, SHIPPED, _observations, small_logits_query


def _choices(grammar: Grammar, ids: list[int]) -> int:
    """The number of real choices (positions not forced by the grammar) of an answer."""
    return sum(grammar.walk(ids)[1])


def _drafts(answer: list[int], other: list[int], vocab: int) -> dict[str, list[int]]:
    """Drafts of every kind for a query whose answer is ``answer``."""
    grammar_free = np.random.default_rng(len(answer)).integers(0, vocab, size=len(answer)).tolist()
    j = len(answer) // 2
    return {
        "right": answer,
        "empty": [],
        "other query's answer": other,
        "diverging at the middle": [*answer[:j], *other[j:]],
        "longer than the answer": [*answer[:-1], *answer[1:-1], EOS],
        "after <eos>": [*answer, *answer[1:]],
        "random ids": grammar_free,
        "without <bos>": answer[1:],
    }


@pytest.mark.parametrize(("task", "variant"), SHIPPED)
def test_shipped_checkpoints_give_the_same_answers_whatever_the_draft(task: str, variant: str) -> None:
    ckpt = load_checkpoint(pretrained_path(task, variant))
    net, size = ckpt.net.eval(), ckpt.config.image_size
    grammar = Grammar(ckpt.tokenizer, ckpt.config.answer)
    queries = []
    for i, image in enumerate(_observations(size, 2)[1:3]):  # a scene and noise: different answers
        pixels = resize_uint8(torch.from_numpy(image)[None], size)
        wrist = pixels.flip(1) if ckpt.config.wrist else None
        instr = torch.tensor([ckpt.tokenizer.text_ids(INSTRUCTIONS[task][i])])
        queries.append((pixels, wrist, instr, decode_answer(net, grammar, pixels, instr, wrist)))
    for (pixels, wrist, instr, expected), (*_, other) in zip(queries, queries[::-1], strict=True):
        for name, draft in _drafts(expected.ids, other.ids, ckpt.tokenizer.vocab_size).items():
            for max_draft in (1, 6):
                got, stats = draft_decode(
                    net, grammar, pixels, instr, wrist, draft=draft, max_draft=max_draft
                )
                assert got == expected, (name, max_draft)
                assert stats.choices == _choices(grammar, expected.ids)
                assert stats.choices <= stats.calls + stats.accepted <= stats.choices + 1
                if name in ("right", "longer than the answer", "after <eos>", "without <bos>"):
                    assert stats.calls < stats.choices, name  # action bins are guessed from the row before
                    own = draft_decode(net, grammar, pixels, instr, wrist, draft=draft, max_draft=max_draft,
                                       actions_from_draft=True)  # fmt: skip
                    assert own[0] == expected
                    assert own[1].accepted == own[1].drafted > 0  # every guess right
                if name == "empty":  # only action bins are guessed (from the row before)
                    bare = draft_decode(
                        net, grammar, pixels, instr, wrist, draft=draft, actions_from_draft=True
                    )
                    assert bare == (expected, DraftStats(calls=stats.choices, choices=stats.choices))


@settings(max_examples=30, deadline=None)
@given(
    spec_index=st.integers(0, len(SPECS) - 1),
    seed=st.integers(0, 2**16),
    pixel=st.integers(0, 255),
    changes=st.lists(st.tuples(st.integers(0, 200), st.integers(0, TOK.vocab_size - 1)), max_size=4),
    cut=st.integers(0, 200),
    max_draft=st.integers(1, 8),
)
def test_random_networks_give_the_same_answers_from_altered_drafts(
    spec_index: int, seed: int, pixel: int, changes: list[tuple[int, int]], cut: int, max_draft: int
) -> None:
    spec = SPECS[spec_index]
    grammar, net, image, instr = _query(spec, seed, pixel)
    expected = decode_answer(net, grammar, image, instr)
    draft = list(expected.ids[:cut])  # cut short, then tokens changed anywhere (or off its end)
    for position, token in changes:
        if position < len(draft):
            draft[position] = token
        else:
            draft.append(token)
    got, stats = draft_decode(net, grammar, image, instr, draft=draft, max_draft=max_draft)
    assert got == expected
    assert stats.accepted <= stats.drafted
    assert stats.choices == _choices(grammar, expected.ids)
    # each call chooses its kept guesses and one more, but the last may end on a kept guess
    assert stats.choices <= stats.calls + stats.accepted <= stats.choices + 1


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), pixel=st.integers(0, 255), wrist=st.booleans())
def test_small_logits_and_a_wrist_camera_give_the_same_answers(seed: int, pixel: int, wrist: bool) -> None:
    net, grammar, image, hand, instr = small_logits_query(seed, pixel, wrist)
    expected = decode_answer(net, grammar, image, instr, hand)
    other = decode_answer(net, grammar, 255 - image, instr, hand)
    for draft in (expected.ids, other.ids):
        assert draft_decode(net, grammar, image, instr, hand, draft=draft, max_draft=4)[0] == expected


def test_guesses_are_keyed_by_grammar_position_and_stop_where_the_grammar_does() -> None:
    spec = SPECS[0]
    grammar = Grammar(TOK, spec)
    ids = decode_answer(_net(spec, 1), grammar, torch.zeros((1, 32, 32, 3), dtype=torch.uint8),
                        torch.tensor([[1]])).ids  # fmt: skip
    guesses = draft_guesses(grammar, ids)
    assert len(guesses) == _choices(grammar, ids)
    assert sorted(guesses.values()) == sorted(
        t for t, c in zip(ids[1:], grammar.walk(ids)[1], strict=True) if c
    )
    assert draft_guesses(grammar, ids[1:]) == guesses == draft_guesses(grammar, [*ids, *ids[1:]])
    assert draft_guesses(grammar, []) == {} == draft_guesses(grammar, [BOS, EOS])
    first_choice = grammar.walk(ids)[1].index(True) + 1
    cut = draft_guesses(grammar, [*ids[: first_choice + 1], EOS, *ids[first_choice + 2 :]])
    assert len(cut) == 1  # the first choice; the forbidden <eos> and what follows are dropped


@pytest.mark.parametrize("max_draft", [0, -3])
def test_max_draft_below_one_is_refused(max_draft: int) -> None:
    spec = SPECS[0]
    image, instr = torch.zeros((1, 32, 32, 3), dtype=torch.uint8), torch.tensor([[1]])
    with pytest.raises(ValueError, match=re.escape(f"max_draft must be >= 1, actual value: {max_draft}")):
        draft_decode(_net(spec, 0), Grammar(TOK, spec), image, instr, max_draft=max_draft)


def test_dropout_in_training_mode_is_refused() -> None:
    net = SPRNet(TINY.model_copy(update={"dropout": 0.3}), TOK.vocab_size).train()
    image, instr = torch.zeros((1, 32, 32, 3), dtype=torch.uint8), torch.tensor([[1]])
    with pytest.raises(ValueError, match=re.escape("draft decoding needs the network in eval mode")):
        draft_decode(net, Grammar(TOK, net.config.answer), image, instr)


@pytest.mark.parametrize("sizes", [[1, 1], [4], [2, 2], [1, 0, 2]])
def test_group_sizes_that_do_not_split_the_block_are_refused(sizes: list[int]) -> None:
    net = _net(SPECS[0], 0)
    blocks = _Blocks(net, net.new_cache(1))
    with pytest.raises(ValueError, match=re.escape(f"group sizes {sizes} do not split the 3 tokens given")):
        blocks.group_logits([BOS, 5, 6], [0, 0, 0], 0, sizes)


def test_the_inexact_block_still_writes_well_formed_answers() -> None:
    spec = SPECS[0]
    grammar, net = Grammar(TOK, spec), _net(spec, 2)
    image, instr = torch.zeros((1, 32, 32, 3), dtype=torch.uint8), torch.tensor([[1]])
    answer = decode_answer(net, grammar, image, instr)
    got, stats = draft_decode(net, grammar, image, instr, draft=answer.ids, max_draft=8, exact=False)
    grammar.walk(got.ids)  # raises unless the answer follows the spec
    assert stats.choices == _choices(grammar, got.ids)


def test_action_bins_are_guessed_from_the_row_before_and_bad_slots_are_dropped() -> None:
    spec = AnswerSpec(count=False, subtasks="none", trajectory=False, chunk=3, action_dims=2)
    grammar = Grammar(TOK, spec)
    act = ACT_BASE
    rows = [t for row in ((1, 2), (3, 4), (5, 6)) for t in (ROW, act + row[0], act + row[1])]
    draft = [BOS, TOK.field_id("actions"), *rows, END, EOS]
    guess = _Guesser(draft_guesses(grammar, draft))
    state, seen = grammar.start(), {}
    table = []  # (kind, guess) at each choice while the draft's own tokens are fed
    for token in draft[1:]:
        if state.forced() is None:
            table.append((state.kind, guess(state, seen)))
        _advance(state, seen, token)
    assert table == [
        (ACT, act + 5),
        (ACT, act + 6),
        (ACT, act + 1),
        (ACT, act + 2),
        (ACT, act + 3),
        (ACT, act + 4),
    ]
    first = grammar.start()
    _advance(first, {}, TOK.field_id("actions"))
    _advance(first, {}, ROW)
    guess.verified(first.slot(), False)
    assert guess(first, {}) is None  # dimension 0 was guessed wrong more often than right
    guess.verified(first.slot(), True)
    assert guess(first, {}) == act + 5
