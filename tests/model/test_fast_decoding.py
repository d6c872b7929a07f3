"""The fast decoder gives the reference decoder's ids and count probability, bit for bit.

The reference (:mod:`spr_reference.model.decoding_reference`) is the decoder as it was before the
fast path: modules, fresh masks, masked full logits. Both run the same kernels on the same
shapes, so equality is exact, not within a tolerance: on the shipped checkpoints with
observations like the ones they were trained on, and on random networks across answer specs.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from spr_reference.model.checkpoint import load_checkpoint
from spr_reference.model.data import synthetic_samples
from spr_reference.model.decoding import decode_answer
from spr_reference.model.decoding_reference import reference_decode_answer, reference_forced, reference_mask
from spr_reference.model.errors import TokenizerError
from spr_reference.model.grammar import AnswerSpec, Grammar, TokenSet
from spr_reference.model.network import SPRNet, resize_uint8
from spr_reference.model.policy import PRETRAINED, pretrained_path

from ._helpers import TINY
from .test_decoding import SPECS, TOK, _net

OBJECTS = ("alphabet soup", "cream cheese", "tomato sauce", "ketchup", "orange juice", "milk")
INSTRUCTIONS = {
    "lift": ("pick up the red cube", "return to initial position"),
    "stack": ("stack the red cube on the green cube", "return to initial position"),
    "libero_object": (
        *(f"pick up the {o} and place it in the basket" for o in OBJECTS),
        "return to initial position",
    ),
}
SHIPPED = [(task, variant) for task, variants in PRETRAINED.items() for variant in variants]


def _observations(size: int, n: int) -> list[np.ndarray]:
    """Scenes like the training data (cube, pad, gripper dot) and two of plain noise."""
    images = [s.image for s in synthetic_samples(n, image_size=size, rng=np.random.default_rng(size))]
    noise = np.random.default_rng(1).integers(0, 256, size=(2, size, size, 3), dtype=np.uint8)
    return [*images, *noise]


@pytest.mark.parametrize(("task", "variant"), SHIPPED)
def test_shipped_checkpoints_decode_the_same_answers(task: str, variant: str) -> None:
    ckpt = load_checkpoint(pretrained_path(task, variant))
    net, size = ckpt.net.eval(), ckpt.config.image_size
    grammar = Grammar(ckpt.tokenizer, ckpt.config.answer)
    instructions = INSTRUCTIONS[task]
    for i, image in enumerate(_observations(size, 4)):
        pixels = resize_uint8(torch.from_numpy(image)[None], size)
        wrist = pixels.flip(1) if ckpt.config.wrist else None  # any image: both decoders see the same
        instr = torch.tensor([ckpt.tokenizer.text_ids(instructions[i % len(instructions)])])
        fast = decode_answer(net, grammar, pixels, instr, wrist)
        assert fast == reference_decode_answer(net, grammar, pixels, instr, wrist)
        assert (fast.count_probability is None) == (not ckpt.config.answer.count)


def test_every_instruction_of_the_libero_model_decodes_the_same() -> None:
    ckpt = load_checkpoint(pretrained_path("libero_object"))
    grammar = Grammar(ckpt.tokenizer, ckpt.config.answer)
    image = torch.from_numpy(_observations(128, 1)[0])[None]
    wrist = image.flip(1) if ckpt.config.wrist else None
    for text in INSTRUCTIONS["libero_object"]:
        instr = torch.tensor([ckpt.tokenizer.text_ids(text)])
        assert decode_answer(ckpt.net, grammar, image, instr, wrist) == reference_decode_answer(
            ckpt.net, grammar, image, instr, wrist
        )


@settings(max_examples=25, deadline=None)
@given(
    spec_index=st.integers(0, len(SPECS) - 1),
    seed=st.integers(0, 2**16),
    pixel=st.integers(0, 255),
    words=st.integers(1, 40),
)
def test_random_networks_decode_the_same_answers(spec_index: int, seed: int, pixel: int, words: int) -> None:
    spec = SPECS[spec_index]
    grammar = Grammar(TOK, spec)
    net = _net(spec, seed)
    image = torch.full((1, 32, 32, 3), pixel, dtype=torch.uint8)
    instr = torch.tensor([TOK.text_ids(" ".join(["pick up the bowl"] * words))])  # also over the limit
    fast = decode_answer(net, grammar, image, instr)
    assert fast == reference_decode_answer(net, grammar, image, instr)
    assert decode_answer(net, grammar, image, instr, follow=fast.ids) == fast


def small_logits_query(
    seed: int, pixel: int, wrist: bool, shared: bool = False
) -> tuple[SPRNet, Grammar, torch.Tensor, torch.Tensor | None, torch.Tensor]:
    """A network, grammar, image, wrist image (or ``None``) and instruction of a close-call query.

    Unscaled random weights give small logits with close runners-up: rounding would show there.
    """
    update = {
        "answer": AnswerSpec(chunk=3),
        "wrist": wrist,
        "wrist_grid": 2,
        "shared_encoder": wrist and shared,
    }
    config = TINY.model_copy(update=update)
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        net = SPRNet(config, TOK.vocab_size).eval()
    image = torch.full((1, 32, 32, 3), pixel, dtype=torch.uint8)
    hand = torch.full((1, 32, 32, 3), 255 - pixel, dtype=torch.uint8) if wrist else None
    return net, Grammar(TOK, net.config.answer), image, hand, torch.tensor([TOK.text_ids("pick up the bowl")])


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), pixel=st.integers(0, 255), wrist=st.booleans(), shared=st.booleans())
def test_small_logits_and_a_wrist_camera_decode_the_same(
    seed: int, pixel: int, wrist: bool, shared: bool
) -> None:
    net, grammar, image, hand, instr = small_logits_query(seed, pixel, wrist, shared)
    fast = decode_answer(net, grammar, image, instr, hand)
    assert fast == reference_decode_answer(net, grammar, image, instr, hand)


@settings(max_examples=20, deadline=None)
@given(spec_index=st.integers(0, len(SPECS) - 1), seed=st.integers(0, 2**16))
def test_token_sets_hold_the_original_masks_and_forced_tokens(spec_index: int, seed: int) -> None:
    spec = SPECS[spec_index]
    grammar = Grammar(TOK, spec)
    ids = decode_answer(_net(spec, seed), grammar, torch.zeros((1, 32, 32, 3), dtype=torch.uint8),
                        torch.tensor([[1]])).ids  # fmt: skip
    state = grammar.start()
    for token in ids[1:]:
        allowed = state.allowed()
        assert torch.equal(allowed.mask, reference_mask(state))
        assert torch.equal(allowed.blocked, ~allowed.mask)
        assert allowed.members == set(allowed.mask.nonzero().flatten().tolist())
        if allowed.span is not None:
            assert allowed.members == set(range(*allowed.span))
        assert state.forced() == reference_forced(state)
        state.feed(token)
    assert state.forced() is None and reference_forced(state) is None


@pytest.mark.parametrize(
    ("mask", "choice", "span", "forced"),
    [
        ([False, True, True, False], False, (1, 3), None),
        ([False, True, False, True], False, None, None),
        ([False, False, True, False], False, (2, 3), 2),
        ([False, False, True, False], True, (2, 3), None),  # a choice of one (a count with max_count 0)
        ([False, False, False, False], False, None, None),
    ],
)
def test_token_set_of_a_mask(
    mask: list[bool], choice: bool, span: tuple[int, int] | None, forced: int | None
) -> None:
    allowed = TokenSet.of(torch.tensor(mask), choice=choice)
    assert (allowed.span, allowed.forced) == (span, forced)
    assert allowed.members == {i for i, m in enumerate(mask) if m}


@pytest.mark.parametrize("token", [-1, TOK.vocab_size, 10**6])
def test_feeding_a_token_outside_the_vocabulary_names_it(token: int) -> None:
    state = Grammar(TOK, AnswerSpec()).start()
    with pytest.raises(TokenizerError, match=re.escape(f"token {token} does not follow the answer spec")):
        state.feed(token)


def test_the_shipped_checkpoints_are_all_covered() -> None:
    folder = Path(pretrained_path()).parent
    assert len(SHIPPED) == len(list(folder.glob("*.safetensors")))


def test_dropout_in_training_mode_draws_as_the_reference_does() -> None:
    with torch.random.fork_rng():
        torch.manual_seed(3)
        net = SPRNet(TINY.model_copy(update={"dropout": 0.3}), TOK.vocab_size).train()
    grammar = Grammar(TOK, net.config.answer)
    image = torch.full((1, 32, 32, 3), 9, dtype=torch.uint8)
    instr = torch.tensor([TOK.text_ids("pick up the bowl")])
    answers = []
    for decode in (decode_answer, reference_decode_answer):
        with torch.random.fork_rng():
            torch.manual_seed(5)
            answers.append(decode(net, grammar, image, instr))
    assert answers[0] == answers[1]
