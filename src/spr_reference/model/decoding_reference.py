"""The decoder before the fast path of :mod:`spr_reference.model.decoding`, for tests and benchmarks.

It runs the network through its modules (:meth:`SPRNet.extend`, :meth:`SPRNet.answer_embed`,
:meth:`SPRNet.logits`), builds each position's mask with the grammar's original rules (fresh
tensors, ``nonzero`` and ``sum`` to find forced tokens) and masks the full logits: what
:func:`~spr_reference.model.decoding.decode_answer` computed up to 2026-12-15. The fast decoder
must give the same ids and count probability for every network and input; the benchmark
measures its speed against this one.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from spr_reference.model.decoding import DecodedAnswer
from spr_reference.model.errors import TokenizerError
from spr_reference.model.grammar import (
    ACT,
    AFTER_GOAL,
    AFTER_POS,
    AFTER_TRAJ,
    COUNT,
    DEPTH,
    DESC,
    FIELD,
    GX,
    GY,
    PX,
    PY,
    ROWK,
    TX,
    TY,
    Grammar,
    GrammarState,
)
from spr_reference.model.network import SPRNet
from spr_reference.model.vocab import AT, BOS, END, EOS, ROW

__all__ = ["reference_decode_answer", "reference_forced", "reference_mask"]


def _single(grammar: Grammar, token: int) -> torch.Tensor:
    mask = torch.zeros(grammar.tok.vocab_size, dtype=torch.bool)
    mask[token] = True
    return mask


def reference_mask(state: GrammarState) -> torch.Tensor:
    """The mask of the tokens allowed next, built as the original ``GrammarState.mask``."""
    g, k = state.grammar, state.kind
    if k == FIELD:
        return _single(g, state._field_marker())
    if k == DEPTH:
        return g.depth if state.depth < g.spec.depth_tokens else _single(g, END)
    if k == COUNT:
        return g.counts
    if k in (GX, GY, PX, PY, TX, TY):
        return g.numbers
    if k == DESC:
        return g.words_or_at if state.words < g.spec.max_description_words else _single(g, AT)
    if k == AFTER_GOAL:
        more, end = state._can_more(g.spec.max_subtasks), state._can_end(1)
        if more and end:
            mask = g.first_words.clone()
            mask[END] = True
            return mask
        return g.first_words if more else _single(g, END)
    if k in (AFTER_POS, AFTER_TRAJ):
        traj = k == AFTER_TRAJ
        more = state.n < g.spec.max_trajectory if traj else state._can_more(g.spec.max_subtasks)
        end = state.n >= 1 if traj else state._can_end(0)
        if more and end:
            mask = g.numbers.clone()
            mask[END] = True
            return mask
        return g.numbers if more else _single(g, END)
    if k == ROWK:
        return _single(g, ROW if state.n < g.spec.chunk else END)
    if k == ACT:
        return g.actions
    raise TokenizerError("the answer is complete: nothing may follow <eos>")


def reference_forced(state: GrammarState) -> int | None:
    """The only allowed next token or ``None``, found as the original ``GrammarState.forced``."""
    k = state.kind
    if k in (FIELD, ROWK) or (k == DEPTH and state.depth >= state.grammar.spec.depth_tokens):
        return int(reference_mask(state).nonzero()[0])
    if k in (DESC, AFTER_GOAL, AFTER_POS, AFTER_TRAJ):
        mask = reference_mask(state)
        return int(mask.nonzero()[0]) if int(mask.sum()) == 1 else None
    return None


@torch.inference_mode()
def reference_decode_answer(
    net: SPRNet,
    grammar: Grammar,
    image: torch.Tensor,
    instruction: torch.Tensor,
    wrist: torch.Tensor | None = None,
    *,
    follow: Sequence[int] | None = None,
    gripper: torch.Tensor | None = None,
) -> DecodedAnswer:
    """The answer ids and count probability, decoded as before the fast path (same arguments)."""
    cache = net.new_cache(1)
    net.extend(
        net.prefix(image, wrist, instruction[:, : net.config.max_instruction_tokens], gripper),
        cache,
        full_prefix=True,
    )
    state = grammar.start()
    ids, slots = [BOS], [state.slot()]
    fed = 0
    limit = net.config.max_answer_tokens
    count_probability: float | None = None
    while True:
        while (forced := reference_forced(state)) is not None:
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
        logits = logits.masked_fill(~reference_mask(state), float("-inf"))
        token = int(torch.argmax(logits)) if follow is None else int(follow[len(ids)])
        if state.kind == COUNT:
            count_probability = float(torch.softmax(logits.float(), dim=-1)[token])
        state.feed(token)
        ids.append(token)
        if token == EOS:
            return DecodedAnswer(ids, count_probability)
        slots.append(state.slot())
