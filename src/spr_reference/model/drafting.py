"""Draft-and-verify decoding: a guessed continuation checked in one network call.

In closed loop, consecutive queries of an episode give similar answers: the same subtasks, points
and actions that move a little. :func:`draft_decode` takes such a *draft* (the previous answer's
ids) and, at each network call, feeds the tokens decoded so far *and* the draft's guess of what
follows, as far as the guess goes; it takes the greedy choice at every guessed position, keeps the
longest prefix where the guess was that choice plus the first choice that differs, and rolls the
key-value cache back to what it kept. Verification is exact, so the answer is the greedy answer.

It is also **the same answer, bit for bit, as** :func:`~spr_reference.model.decoding.decode_answer`
**without a draft**: a block's rows are computed with the numerics of the one-group-per-call decoder
(:meth:`~spr_reference.model.decoding._Blocks.group_logits`), because a matrix product's rows on
this CPU change in their last bits with the number of rows. ``tests/model/test_drafting.py``
asserts it on the shipped checkpoints.

The draft is aligned by grammar position, not by index: the guess for a choice is the previous
answer's token at the same *slot* (what is predicted: ``x`` of point 2, action dimension 5...)
and the same occurrence of that slot, so a description one word longer does not shift the
trajectory and actions after it. Action bins are guessed from the row before (see
:class:`_Guesser`), and a slot guessed wrong more often than right is no longer guessed.

On this CPU it is slower than one call per choice at closed-loop hit rates (an exact block runs
as many products as separate calls): ``docs/performance.md``, "Decoding latency"; opt-in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import torch

from spr_reference.model.decoding import DecodedAnswer, _best, _Blocks
from spr_reference.model.errors import TokenizerError
from spr_reference.model.grammar import ACT, COUNT, Grammar, GrammarState
from spr_reference.model.network import SPRNet
from spr_reference.model.vocab import BOS, EOS

__all__ = ["DraftStats", "draft_decode", "draft_guesses"]

Key = tuple[int, int]
"""A grammar position: (slot id, how many times that slot came before in the answer)."""
Seen = dict[int, tuple[int, ...]]
"""The tokens taken so far at each slot, in order."""


@dataclass
class DraftStats:
    """What one draft decode did.

    Attributes:
        calls: network calls after the prefix (the decoder without a draft makes one per choice).
        choices: tokens the network chose (grammar-forced ones not counted).
        drafted: guessed tokens fed for verification.
        accepted: guessed tokens that were the network's choice.
    """

    calls: int = 0
    choices: int = 0
    drafted: int = 0
    accepted: int = 0


def draft_guesses(grammar: Grammar, draft: Sequence[int]) -> dict[Key, int]:
    """The guess of ``draft`` (an answer, ``<bos>`` first or not) at each grammar position.

    The draft is walked through the grammar up to its ``<eos>`` or the first token the grammar
    forbids (what follows is not a position of this grammar: it is dropped).
    """
    state = grammar.start()
    seen: Seen = {}
    guesses: dict[Key, int] = {}
    tokens = [int(t) for t in draft]
    for token in tokens[1:] if tokens[:1] == [BOS] else tokens:
        if state.forced() is None:
            slot = state.slot()
            guesses[(slot, len(seen.get(slot, ())))] = token
        if not _advance(state, seen, token):
            break
    return guesses


def _advance(state: GrammarState, seen: Seen, token: int) -> bool:
    """Feed ``token`` and note it at its slot; ``False`` when the grammar forbids it or it ends the answer."""
    slot = state.slot()
    try:
        state.feed(token)
    except TokenizerError:
        return False
    seen[slot] = (*seen.get(slot, ()), token)
    return token != EOS


class _Guesser:
    """The guess at a grammar position, and which positions are worth guessing in this answer.

    A description word, count or point is guessed as the draft's token at the same slot and
    occurrence; an action bin as the bin of the same dimension in the row before (the draft's last
    row for the first row: the new chunk starts where the previous one ended), or with
    ``actions_from_draft`` as the draft's bin at the same position. A slot whose guesses were
    wrong more often than right in this answer is not guessed any more.
    """

    def __init__(self, guesses: dict[Key, int], *, actions_from_draft: bool = False) -> None:
        self.at = guesses
        self.actions_from_draft = actions_from_draft
        self.last = {slot: token for (slot, _), token in sorted(guesses.items())}
        self.score: dict[int, int] = {}  # right minus wrong guesses per slot

    def __call__(self, state: GrammarState, seen: Seen) -> int | None:
        slot = state.slot()
        if self.score.get(slot, 0) < 0:
            return None
        taken = seen.get(slot, ())
        if state.kind == ACT and not self.actions_from_draft:
            return taken[-1] if taken else self.last.get(slot)
        return self.at.get((slot, len(taken)))

    def verified(self, slot: int, right: bool) -> None:
        self.score[slot] = self.score.get(slot, 0) + (1 if right else -1)


@torch.inference_mode()
def draft_decode(
    net: SPRNet,
    grammar: Grammar,
    image: torch.Tensor,
    instruction: torch.Tensor,
    wrist: torch.Tensor | None = None,
    *,
    draft: Sequence[int] = (),
    max_draft: int = 2,
    exact: bool = True,
    actions_from_draft: bool = False,
) -> tuple[DecodedAnswer, DraftStats]:
    """The greedy answer of one query, verifying ``draft``'s guesses in blocks; and what it did.

    Args:
        net: the network (in eval mode; dropout would draw differently from one-token decoding).
        grammar: the answer grammar of the network's spec and tokenizer.
        image: uint8 ``(1, H, W, 3)``.
        instruction: instruction ids ``(1, Li)`` without padding.
        wrist: uint8 wrist image ``(1, H, W, 3)`` or ``None``.
        draft: a guess of the answer (e.g. the previous query's ids); any ids, even ones that do
            not follow the grammar (the guess stops there). Empty: only action bins are guessed
            (from the row before), or, with ``actions_from_draft``, one call per choice.
        max_draft: at most this many guessed tokens per call (``>= 1``).
        exact: ``False``: each block in one product per weight and one attention (faster, but
            its logits differ in their last bits from one call per choice: a near tie may go
            the other way); for measurement only.
        actions_from_draft: guess action bins from the draft too (the default guesses them from
            the row before, which is right more often in closed loop).

    Returns:
        What :func:`~spr_reference.model.decoding.decode_answer` returns, bit for bit (with
        ``exact``), and the stats.

    Raises:
        ValueError: ``max_draft < 1``, dropout active, or the answer does not fit.
    """
    if max_draft < 1:
        raise ValueError(f"max_draft must be >= 1, actual value: {max_draft}")
    if net.training and net.config.dropout > 0:
        raise ValueError("draft decoding needs the network in eval mode (dropout is active)")
    guesser = _Guesser(draft_guesses(grammar, draft), actions_from_draft=actions_from_draft)
    cache = net.new_cache(1)
    net.extend(
        net.prefix(image, wrist, instruction[:, : net.config.max_instruction_tokens]), cache, full_prefix=True
    )
    blocks = _Blocks(net, cache)
    stats = DraftStats()
    state, seen = grammar.start(), Seen()
    ids, slots = [BOS], [state.slot()]
    fed, base = 0, cache.length  # answer positions in the cache; the prefix's length
    limit = net.config.max_answer_tokens
    count_probability: float | None = None
    while True:
        if _take_forced(state, seen, ids, slots):
            return DecodedAnswer(ids, count_probability), stats
        if len(ids) >= limit:
            raise ValueError(
                f"the answer does not fit in max_answer_tokens ({limit}); raise it in the config"
            )
        block, block_slots, sizes = ids[fed:], slots[fed:], [len(ids) - fed]
        guessed = _guess_groups(state, seen, guesser, block, block_slots, sizes, max_draft, limit - fed)
        logits = blocks.group_logits(block, block_slots, fed, sizes, exact=exact)
        stats.calls += 1
        stats.drafted += len(guessed)
        kept = 0  # group i's logits choose the token at the position of guess i
        for row in range(len(sizes)):
            allowed = state.allowed()
            token = _best(logits[row], allowed)
            if state.kind == COUNT:
                masked = logits[row].masked_fill(allowed.blocked, float("-inf"))
                count_probability = float(torch.softmax(masked.float(), dim=-1)[token])
            stats.choices += 1
            right = row < len(guessed) and guessed[row] == token
            if row < len(guessed):
                guesser.verified(state.slot(), right)
            kept += right
            stats.accepted += right
            ids.append(token)
            if not _advance(state, seen, token):
                return DecodedAnswer(ids, count_probability), stats
            slots.append(state.slot())
            if not right:
                break
            if _take_forced(state, seen, ids, slots):
                return DecodedAnswer(ids, count_probability), stats
        fed += sum(sizes[: kept + 1])
        cache.length = base + fed


def _guess_groups(
    state: GrammarState,
    seen: Seen,
    guesser: _Guesser,
    block: list[int],
    block_slots: list[int],
    sizes: list[int],
    max_draft: int,
    room: int,
) -> list[int]:
    """Extend ``block`` (its slots and group ``sizes``) with the guessed continuation; the guesses.

    Each guess allowed by the grammar is taken, on a copy of ``state``; its group (the guess and
    the forced tokens after it) is fed only when it neither ends the answer nor passes ``room``
    positions, and the guessing stops after ``max_draft`` guesses or the first missing or
    forbidden one. The last group's logits choose the token after the last group fed.
    """
    spec, spec_seen = replace(state), dict(seen)
    guessed: list[int] = []
    while len(guessed) < max_draft:
        guess = guesser(spec, spec_seen)
        if guess is None or guess not in spec.allowed().members:
            break
        guessed.append(guess)
        group = [guess]
        group_slots: list[int] = []
        if not _advance(spec, spec_seen, guess):
            break
        group_slots.append(spec.slot())
        if _take_forced(spec, spec_seen, group, group_slots) or len(block) + len(group) >= room:
            break
        block += group
        block_slots += group_slots
        sizes.append(len(group))
    return guessed


def _take_forced(state: GrammarState, seen: Seen, ids: list[int], slots: list[int]) -> bool:
    """Append the forced tokens that follow (and their slots); ``True`` when ``<eos>`` ends the answer."""
    while (forced := state.allowed().forced) is not None:
        _advance(state, seen, forced)
        ids.append(forced)
        if forced == EOS:
            return True
        slots.append(state.slot())
    return False
