"""Greedy constrained decoding with a key-value cache.

The prefix (image and instruction tokens) is run once. Then, at each step, the grammar's mask
keeps only the allowed tokens and the best one is taken; runs of forced tokens (field markers,
``<row>``, ``<end>``) are appended without asking the network and fed together in the next
call, so the number of network calls is the number of real choices.

:func:`decode_answer` also reports the probability the network gave the count it chose (the
softmax over the allowed count tokens at that step); :func:`greedy_decode` returns the ids only.
Both take the same tokens: the probability is read off, never used to choose.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import torch

from spr_reference.model.grammar import COUNT, Grammar
from spr_reference.model.network import SPRNet
from spr_reference.model.tokenizer import BOS, EOS

__all__ = ["DecodedAnswer", "decode_answer", "greedy_decode"]


class DecodedAnswer(NamedTuple):
    """One decoded answer.

    Attributes:
        ids: the answer ids (``<bos>`` .. ``<eos>``).
        count_probability: the softmax probability of the count token taken, among the count
            tokens the grammar allowed (``None`` for an answer spec without a count).
    """

    ids: list[int]
    count_probability: float | None


def greedy_decode(
    net: SPRNet,
    grammar: Grammar,
    image: torch.Tensor,
    instruction: torch.Tensor,
    wrist: torch.Tensor | None = None,
    *,
    follow: Sequence[int] | None = None,
) -> list[int]:
    """The answer ids (``<bos>`` .. ``<eos>``) for one query (see :func:`decode_answer`)."""
    return decode_answer(net, grammar, image, instruction, wrist, follow=follow).ids


@torch.inference_mode()
def decode_answer(
    net: SPRNet,
    grammar: Grammar,
    image: torch.Tensor,
    instruction: torch.Tensor,
    wrist: torch.Tensor | None = None,
    *,
    follow: Sequence[int] | None = None,
) -> list[int]:
    """The answer ids (``<bos>`` .. ``<eos>``) for one query.

    Args:
        net: the network (in eval mode).
        grammar: the answer grammar of the network's spec and tokenizer.
        image: uint8 ``(1, H, W, 3)``.
        instruction: instruction ids ``(1, Li)`` without padding.
        wrist: uint8 wrist image ``(1, H, W, 3)`` or ``None``.
        follow: a full answer (``<bos>`` .. ``<eos>``) to take at every choice instead of the
            best token; the network runs exactly as in greedy decoding (for benchmarks).

    Returns:
        The ids (they always decode to a well-formed answer) and the count's probability.
    """
    cache = net.new_cache(1)
    net.extend(
        net.prefix(image, wrist, instruction[:, : net.config.max_instruction_tokens]), cache, full_prefix=True
    )
    state = grammar.start()
    ids, slots = [BOS], [state.slot()]
    fed = 0  # answer positions already in the cache
    limit = net.config.max_answer_tokens
    count_probability: float | None = None
    while True:
        while (forced := state.forced()) is not None:
            if state.kind == COUNT:  # one count allowed (max_count=0): certain
                count_probability = 1.0
            state.feed(forced)
            ids.append(forced)
            if forced == EOS:
                return DecodedAnswer(ids, count_probability)
            slots.append(state.slot())
        if len(ids) >= limit:
            raise ValueError(
                f"the answer does not fit in max_answer_tokens ({limit}); raise it in the config"
            )
        new = torch.tensor([ids[fed:]])
        x = net.answer_embed(new, torch.tensor([slots[fed:]]), start=fed)
        h = net.extend(x, cache)
        fed = len(ids)
        logits = net.logits(h[:, -1])[0]
        logits = logits.masked_fill(~state.mask(), float("-inf"))
        token = int(torch.argmax(logits)) if follow is None else int(follow[len(ids)])
        if state.kind == COUNT:
            count_probability = float(torch.softmax(logits.float(), dim=-1)[token])
        state.feed(token)
        ids.append(token)
        if token == EOS:
            return DecodedAnswer(ids, count_probability)
        slots.append(state.slot())
