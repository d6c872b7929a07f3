"""Greedy constrained decoding with a key-value cache.

The prefix (image and instruction tokens) is run once. Then, at each step, the grammar's mask
keeps only the allowed tokens and the best one is taken; runs of forced tokens (field markers,
``<row>``, ``<end>``) are appended without asking the network and fed together in the next
call, so the number of network calls is the number of real choices.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from spr_reference.model.grammar import Grammar
from spr_reference.model.network import SPRNet
from spr_reference.model.tokenizer import BOS, EOS

__all__ = ["greedy_decode"]


@torch.inference_mode()
def greedy_decode(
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
        The ids; they always decode to a well-formed answer.
    """
    cache = net.new_cache(1)
    net.extend(
        net.prefix(image, wrist, instruction[:, : net.config.max_instruction_tokens]), cache, full_prefix=True
    )
    state = grammar.start()
    ids, slots = [BOS], [state.slot()]
    fed = 0  # answer positions already in the cache
    limit = net.config.max_answer_tokens
    while True:
        while (forced := state.forced()) is not None:
            state.feed(forced)
            ids.append(forced)
            if forced == EOS:
                return ids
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
        state.feed(token)
        ids.append(token)
        if token == EOS:
            return ids
        slots.append(state.slot())
