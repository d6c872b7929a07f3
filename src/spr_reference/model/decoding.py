"""Constrained decoding with a key-value cache: greedy, or sampled at a temperature.

The prefix (image and instruction tokens) is run once. Then, at each step, the grammar's mask
keeps only the allowed tokens and the best one is taken (or, with ``temperature > 0``, one is
drawn from the softmax of the allowed logits divided by the temperature, with the caller's seeded
``torch.Generator``: what :class:`~spr_reference.model.retry.SampledRetry` uses after a rewind);
runs of forced tokens (field markers, ``<row>``, ``<end>``) are appended without asking the
network and fed together in the next call, so the number of network calls is the number of real
choices.

:func:`decode_answer` also reports the probability the network gave the count it chose (the
softmax over the allowed count tokens at that step); :func:`greedy_decode` returns the ids only.
Both take the same tokens: the probability is read off, never used to choose.

Each network call is a few dozen tiny tensor operations, so their Python and dispatch overhead
is most of an answer's time. The decoder therefore runs the decoder blocks itself, from the
weights fetched once per answer, with the same kernels on tensors of the same shapes as
:meth:`SPRNet.extend` (the ids come out bit for bit the same, see
:mod:`spr_reference.model.decoding_reference`); it takes the grammar's precomputed
:class:`~spr_reference.model.grammar.TokenSet` at each position and the argmax over the
allowed id range of the logits, without masking the whole vocabulary.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
import torch.nn.functional as F

from spr_reference.model.grammar import COUNT, Grammar, TokenSet
from spr_reference.model.network import KVCache, SPRNet
from spr_reference.model.vocab import BOS, EOS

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
    gripper: torch.Tensor | None = None,
) -> list[int]:
    """The answer ids (``<bos>`` .. ``<eos>``) for one query (see :func:`decode_answer`)."""
    return decode_answer(net, grammar, image, instruction, wrist, follow=follow, gripper=gripper).ids


class _Blocks:
    """The decoder blocks of one network as plain tensors, run on one sequence with a cache.

    The maths is :class:`~spr_reference.model.network.Block`'s, op for op: the same kernels
    (``addmm`` with the transposed weight, as ``F.linear`` calls it) on tensors of the same
    shapes and layouts, so the same bits, without the module machinery around each call.
    """

    def __init__(self, net: SPRNet, cache: KVCache) -> None:
        self.cache = cache
        self.layers = [
            (b.ln1.weight, b.ln1.bias, b.ln1.eps, b.qkv.weight.t(), b.qkv.bias, b.out.weight.t(), b.out.bias,
             b.ln2.weight, b.ln2.bias, b.ln2.eps, b.mlp[0].weight.t(), b.mlp[0].bias, b.mlp[2].weight.t(),
             b.mlp[2].bias, cache.kv[i], cache.k[i], cache.v[i])
            for i, b in enumerate(net.blocks)
        ]  # fmt: skip
        self.heads = net.config.heads
        self.dropout = net.config.dropout if net.training else 0.0
        self.embed = net.embed.weight
        self.head_weight = net.embed.weight.t()
        self.slot = net.slot.weight
        self.pos = net.answer_pos
        self.segment = net.segment[3]
        ln = net.ln
        self.head = (ln.weight, ln.bias, ln.eps)

    def _inputs(self, ids: list[int], slots: list[int], start: int) -> tuple[torch.Tensor, int, int]:
        """The input rows of answer tokens ``ids`` at positions ``start..``, and the cache span they fill."""
        n = len(ids)
        if n == 1:  # the usual step; the same values as embedding lookups of (1, 1) id tensors
            x = self.embed.select(0, ids[0]) + self.slot.select(0, slots[0])
            x = (x + self.pos.select(0, start) + self.segment).view(1, -1)
        else:
            x = (
                torch.embedding(self.embed, torch.tensor(ids))
                + torch.embedding(self.slot, torch.tensor(slots))
                + self.pos[start : start + n]
                + self.segment
            )
        first = self.cache.length
        if first + n > self.cache.max_len:
            raise ValueError(f"the answer is longer than the cache ({self.cache.max_len} positions)")
        return x, first, first + n

    def logits(self, ids: list[int], slots: list[int], start: int) -> torch.Tensor:
        """The logits ``(V,)`` after answer tokens ``ids`` (with ``slots``) at positions ``start..``."""
        n = len(ids)
        x, first, stop = self._inputs(ids, slots, start)
        cache = self.cache
        mask = torch.arange(stop)[None, :] <= (first + torch.arange(n))[:, None] if n > 1 else None
        d = x.shape[-1]
        shape, heads, p = (d,), self.heads, self.dropout
        addmm, layer_norm, attention = torch.addmm, torch.layer_norm, F.scaled_dot_product_attention
        gelu_ = torch._C._nn.gelu_
        for ln1w, ln1b, eps1, wqkv, bqkv, wo, bo, ln2w, ln2b, eps2, wu, bu, wd, bd, kv, kc, vc in self.layers:
            h = layer_norm(x, shape, ln1w, ln1b, eps1)
            qkv = addmm(bqkv, h, wqkv).view(1, n, 3, heads, d // heads).permute(2, 0, 3, 1, 4)
            kv.narrow(3, first, n).copy_(qkv.narrow(0, 1, 2))
            att = attention(qkv.select(0, 0), kc.narrow(2, 0, stop), vc.narrow(2, 0, stop), attn_mask=mask)
            a = addmm(bo, att.transpose(1, 2).reshape(n, d), wo)
            x = x + F.dropout(a, p, True) if p > 0 else x.add_(a)
            a = addmm(bd, gelu_(addmm(bu, layer_norm(x, shape, ln2w, ln2b, eps2), wu)), wd)
            x = x + F.dropout(a, p, True) if p > 0 else x.add_(a)
        cache.length = stop
        w, b, eps = self.head
        return torch.mm(layer_norm(x.narrow(0, n - 1, 1), shape, w, b, eps), self.head_weight).view(-1)


def _best(logits: torch.Tensor, allowed: TokenSet) -> int:
    """The first highest logit among the allowed tokens (what ``argmax`` of the masked logits gives)."""
    if allowed.span is not None:
        start, stop = allowed.span
        return int(torch.argmax(logits[start:stop])) + start
    return int(torch.argmax(logits.masked_fill(allowed.blocked, float("-inf"))))


def _draw(logits: torch.Tensor, allowed: TokenSet, temperature: float, generator: torch.Generator) -> int:
    """One allowed token drawn from ``softmax(logits / temperature)`` over the allowed tokens."""
    probs = torch.softmax(logits.masked_fill(allowed.blocked, float("-inf")).float() / temperature, dim=-1)
    return int(torch.multinomial(probs, 1, generator=generator))


@torch.inference_mode()
def decode_answer(
    net: SPRNet,
    grammar: Grammar,
    image: torch.Tensor,
    instruction: torch.Tensor,
    wrist: torch.Tensor | None = None,
    *,
    follow: Sequence[int] | None = None,
    temperature: float = 0.0,
    generator: torch.Generator | None = None,
    gripper: torch.Tensor | None = None,
) -> DecodedAnswer:
    """The answer ids (``<bos>`` .. ``<eos>``) for one query, and the count's probability.

    Args:
        net: the network (in eval mode).
        grammar: the answer grammar of the network's spec and tokenizer.
        image: uint8 ``(1, H, W, 3)``.
        instruction: instruction ids ``(1, Li)`` without padding.
        wrist: uint8 wrist image ``(1, H, W, 3)`` or ``None``.
        follow: a full answer (``<bos>`` .. ``<eos>``) to take at every choice instead of the
            best token; the network runs exactly as in greedy decoding (for benchmarks).
        temperature: ``0`` (greedy, the default) or the temperature each choice is drawn at.
        generator: the seeded generator the draws take (required with ``temperature > 0``).
        gripper: the finger distance ``(1,)`` in metres (``ModelConfig.gripper_width`` models).

    Returns:
        The ids (they always decode to a well-formed answer) and the count's probability
        (greedy or not, the probability the network gave the count token taken).

    Raises:
        ValueError: a negative or non-finite temperature, or a temperature without a generator.
    """
    if not (temperature >= 0 and math.isfinite(temperature)):
        raise ValueError(f"temperature must be a finite number >= 0, actual value: {temperature!r}")
    if temperature > 0 and generator is None:
        raise ValueError("sampling (temperature > 0) needs a seeded torch.Generator")
    cache = net.new_cache(1)
    net.extend(
        net.prefix(image, wrist, instruction[:, : net.config.max_instruction_tokens], gripper),
        cache,
        full_prefix=True,
    )
    blocks = _Blocks(net, cache)
    state = grammar.start()
    ids, slots = [BOS], [state.slot()]
    fed = 0  # answer positions already in the cache
    limit = net.config.max_answer_tokens
    count_probability: float | None = None
    while True:
        allowed = state.allowed()
        while (forced := allowed.forced) is not None:
            state.feed(forced)
            ids.append(forced)
            if forced == EOS:
                return DecodedAnswer(ids, count_probability)
            slots.append(state.slot())
            allowed = state.allowed()
        if len(ids) >= limit:
            raise ValueError(
                f"the answer does not fit in max_answer_tokens ({limit}); raise it in the config"
            )
        logits = blocks.logits(ids[fed:], slots[fed:], fed)
        fed = len(ids)
        if generator is None or temperature == 0:
            token = _best(logits, allowed)
        else:
            token = _draw(logits, allowed, temperature, generator)
        if follow is not None:
            token = int(follow[len(ids)])
        if state.kind == COUNT:
            masked = logits.masked_fill(allowed.blocked, float("-inf"))
            count_probability = float(torch.softmax(masked.float(), dim=-1)[token])
        state.feed(token)
        ids.append(token)
        if token == EOS:
            return DecodedAnswer(ids, count_probability)
        slots.append(state.slot())
