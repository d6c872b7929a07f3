"""Constrained decoding: whatever the weights, every answer is well formed and parses strictly."""

from __future__ import annotations

import re

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import parse_plan
from spr_reference.model.decoding import decode_answer, greedy_decode
from spr_reference.model.errors import TokenizerError
from spr_reference.model.grammar import AnswerSpec, Grammar
from spr_reference.model.network import SPRNet
from spr_reference.model.tokenizer import SPRTokenizer
from spr_reference.model.vocab import AT, BOS, END, EOS

from ._helpers import TINY

TOK = SPRTokenizer.build(["pick up the black bowl", "and , [1, 2] place it on the plate,", "at", "x" * 30])
SPECS = [
    AnswerSpec(chunk=2),
    AnswerSpec(subtasks="positions", chunk=1, max_count=3),
    AnswerSpec(count=False, subtasks="none", chunk=3),
    AnswerSpec(count=False, subtasks="goals", tie_count=False, max_subtasks=3, chunk=0, depth_tokens=5),
    AnswerSpec(depth_tokens=4, max_description_words=2, chunk=1, action_dims=3),
]


def _query(spec: AnswerSpec, seed: int, pixel: int) -> tuple[Grammar, SPRNet, torch.Tensor, torch.Tensor]:
    """The grammar, a random network (:func:`_net`), a plain image and an instruction."""
    image = torch.full((1, 32, 32, 3), pixel, dtype=torch.uint8)
    return Grammar(TOK, spec), _net(spec, seed), image, torch.tensor([TOK.text_ids("pick up the bowl")])


def _net(spec: AnswerSpec, seed: int) -> SPRNet:
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        net = SPRNet(TINY.model_copy(update={"answer": spec}), TOK.vocab_size).eval()
        with torch.no_grad():  # large random logits make the decoder pick odd tokens
            net.embed.weight.mul_(torch.empty_like(net.embed.weight).uniform_(0, 200))
    return net


@settings(max_examples=30, deadline=None)
@given(spec_index=st.integers(0, len(SPECS) - 1), seed=st.integers(0, 2**16), pixel=st.integers(0, 255))
def test_every_decoded_answer_parses_strictly(spec_index: int, seed: int, pixel: int) -> None:
    spec = SPECS[spec_index]
    grammar = Grammar(TOK, spec)
    image = torch.full((1, 32, 32, 3), pixel, dtype=torch.uint8)
    ids = greedy_decode(_net(spec, seed), grammar, image, torch.tensor([TOK.text_ids("pick up the bowl")]))
    assert ids[0] == BOS and ids[-1] == EOS
    text = TOK.decode(ids)
    plan = parse_plan(text, strict=True, action_decoder=None if not spec.chunk else _decoder())
    assert TOK.encode(text) == ids
    fields = set(spec.fields()) - {"goals", "positions"}
    names = {"depth": "depth", "count": "count", "traj": "trajectory", "actions": "actions"}
    assert {names[f] for f in fields} <= plan.present
    if spec.tied and plan.subtasks is not None:
        assert len(plan.subtasks) == plan.count
    if plan.trajectory is not None:
        assert 1 <= len(plan.trajectory) <= spec.max_trajectory
    if spec.chunk:
        assert len(plan.actions) == spec.chunk and all(len(r) == spec.action_dims for r in plan.actions)
    if spec.depth_tokens:
        assert len(plan.depth) == spec.depth_tokens


def _decoder():
    from progress_monitor import ActionDecoder
    from spr_reference.model.tokenizer import token_to_bin

    return ActionDecoder(token_to_bin=token_to_bin)


def test_generation_never_uses_spelled_or_bracketed_words() -> None:
    grammar = Grammar(TOK, AnswerSpec())
    allowed = {TOK.tokens[i] for i in grammar.words.nonzero().flatten().tolist()}
    first = {TOK.tokens[i] for i in grammar.first_words.nonzero().flatten().tolist()}
    assert "w:pick" in first and "w:at" in first
    assert "w:and" in allowed and "w:and" not in first
    assert not any("[" in t or "]" in t for t in allowed)
    assert not any(t.startswith(("c:", "b:")) for t in allowed)


def test_walk_rejects_a_sequence_off_the_spec() -> None:
    grammar = Grammar(TOK, AnswerSpec(chunk=0))
    ids = TOK.encode("The number of subtasks is 1. The positions of subtask goals are [[1, 2]].")
    with pytest.raises(TokenizerError, match="token '<positions>' at position 3 does not follow"):
        grammar.walk(ids)
    good = [BOS, TOK.field_id("count"), 12 + 0, TOK.field_id("positions"), END, TOK.field_id("traj"),
            12 + 1, 12 + 2, END, EOS]  # fmt: skip
    slots, choice = grammar.walk(good)
    assert len(slots) == len(good) - 1
    assert choice == [False, True, False, False, False, True, True, True, False]
    assert AT not in good


def test_spec_length_bound_is_checked() -> None:
    with pytest.raises(ValueError, match=r"max_answer_tokens \(40\) must be >= the longest answer"):
        TINY.model_copy(update={"max_answer_tokens": 40}).model_validate(
            {**TINY.model_dump(), "max_answer_tokens": 40}
        )


@settings(max_examples=20, deadline=None)
@given(spec_index=st.integers(0, len(SPECS) - 1), seed=st.integers(0, 2**16), pixel=st.integers(0, 255))
def test_decode_answer_reads_the_count_probability_without_changing_the_answer(
    spec_index: int, seed: int, pixel: int
) -> None:
    spec = SPECS[spec_index]
    grammar, net, image, instr = _query(spec, seed, pixel)
    ids, probability = decode_answer(net, grammar, image, instr)
    assert ids == greedy_decode(net, grammar, image, instr)
    if not spec.count:
        assert probability is None
    else:  # the greedy choice among max_count + 1 allowed counts has at least 1 / (max_count + 1)
        assert 1 / (spec.max_count + 1) - 1e-6 <= probability <= 1.0
    assert decode_answer(net, grammar, image, instr, follow=ids) == (ids, probability)


def test_a_single_allowed_count_is_certain() -> None:
    spec = AnswerSpec(chunk=1, max_count=0)
    ids, probability = decode_answer(
        _net(spec, 0), Grammar(TOK, spec), torch.zeros((1, 32, 32, 3), dtype=torch.uint8), torch.tensor([[1]])
    )
    assert probability == 1.0 and parse_plan(TOK.decode(ids), action_decoder=_decoder()).count == 0


def _draws(spec: AnswerSpec, seed: int, temperature: float, draw_seed: int) -> list[int]:
    grammar, net, image, instr = _query(spec, seed, 90)
    generator = torch.Generator().manual_seed(draw_seed)
    return decode_answer(net, grammar, image, instr, temperature=temperature, generator=generator).ids


@settings(max_examples=25, deadline=None)
@given(
    spec_index=st.integers(0, len(SPECS) - 1),
    seed=st.integers(0, 2**16),
    temperature=st.floats(0.05, 20.0),
    draw_seed=st.integers(0, 2**31),
)
def test_sampled_answers_are_well_formed_and_reproducible(
    spec_index: int, seed: int, temperature: float, draw_seed: int
) -> None:
    spec = SPECS[spec_index]
    ids = _draws(spec, seed, temperature, draw_seed)
    assert ids == _draws(spec, seed, temperature, draw_seed)  # the generator's seed decides the draws
    assert ids[0] == BOS and ids[-1] == EOS
    text = TOK.decode(ids)
    parse_plan(text, strict=True, action_decoder=None if not spec.chunk else _decoder())
    assert TOK.encode(text) == ids


def test_sampling_draws_other_answers_and_a_cold_temperature_is_greedy() -> None:
    spec = SPECS[0]
    grammar, net, image, instr = _query(spec, 3, 90)
    greedy = decode_answer(net, grammar, image, instr)
    assert decode_answer(net, grammar, image, instr, temperature=0.0).ids == greedy.ids
    assert _draws(spec, 3, 1e-6, 0) == greedy.ids  # the softmax of the scaled logits is one-hot
    hot = {tuple(_draws(spec, 3, 50.0, s)) for s in range(5)}
    assert len(hot) > 1 and tuple(greedy.ids) not in hot


@pytest.mark.parametrize(
    ("temperature", "generator", "message"),
    [
        (-0.5, torch.Generator(), "temperature must be a finite number >= 0, actual value: -0.5"),
        (float("nan"), torch.Generator(), "temperature must be a finite number >= 0, actual value: nan"),
        (float("inf"), torch.Generator(), "temperature must be a finite number >= 0, actual value: inf"),
        (1.0, None, "sampling (temperature > 0) needs a seeded torch.Generator"),
    ],
)
def test_a_bad_temperature_is_refused(
    temperature: float, generator: torch.Generator | None, message: str
) -> None:
    grammar, net, image, instr = _query(SPECS[0], 0, 90)
    with pytest.raises(ValueError, match=re.escape(message)):
        decode_answer(net, grammar, image, instr, temperature=temperature, generator=generator)
