"""Actions as MolmoAct and SPR models read and write them: OpenVLA's LIBERO gripper transform,
q01/q99 normalisation, 256 bins, and the vocabulary tokens of those bins.

Each step is the public code's (file and line in ``docs/curation.md``):

1. **gripper**: LIBERO's ``-1`` open / ``+1`` close becomes ``1 - clip(g, 0, 1)``: ``1`` open,
   ``0`` closed (OpenVLA ``libero_dataset_transform``; SPR's evaluation turns it back with
   ``normalize_gripper_action`` and ``invert_gripper_action``);
2. **statistics** over all (transformed) actions of a suite: ``mean``, ``std``, ``max``, ``min``,
   ``q01``, ``q99`` (numpy's linear quantiles), and ``mask`` (true but for the gripper);
3. **normalisation** where ``mask``: ``clip(2 * (a - q01) / (q99 - q01 + 1e-8) - 1, -1, 1)``; a
   dimension with ``min == max`` becomes 0;
4. **bins**: ``d = digitize(clip(a, -1, 1), linspace(-1, 1, 256))`` in ``1..256``; the bin index a
   decoder reads is ``min(d - 1, 254)`` and the token id is ``vocab_size - d``, so MolmoAct's
   ``vocab_size - id - 1`` gives the bin back, and its bin centre un-normalises to within half a
   bin of the action.

Example:
    >>> stats = action_statistics(np.array([[0.0] * 6 + [-1.0], [1.0] * 6 + [1.0]]))
    >>> ActionCodec(stats).bins(model_actions(np.array([[0.5] * 6 + [1.0]])))[0].tolist()
    [127, 127, 127, 127, 127, 127, 127]
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from progress_monitor import ActionDecoder

__all__ = ["ActionCodec", "action_statistics", "model_actions", "normalise_actions"]

_EDGES: Final = np.linspace(-1.0, 1.0, 256)
_LAST_BIN: Final = 254


def model_actions(actions: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
    """LIBERO actions ``(..., 7)`` with the gripper as OpenVLA's models see it (1 open, 0 closed)."""
    out = np.array(actions, dtype=np.float64)
    out[..., 6] = 1.0 - np.clip(out[..., 6], 0.0, 1.0)
    return out


def action_statistics(actions: NDArray[np.floating[Any]]) -> dict[str, Any]:
    """OpenVLA's statistics dict of ``(N, 7)`` model-space actions, with the normalisation mask.

    Example:
        >>> sorted(action_statistics(np.zeros((3, 7))))
        ['mask', 'max', 'mean', 'min', 'q01', 'q99', 'std']
    """
    a = np.asarray(actions, dtype=np.float64).reshape(-1, 7)
    if len(a) == 0:
        raise ValueError("action statistics need at least one action")
    return {
        "mean": a.mean(0).tolist(),
        "std": a.std(0).tolist(),
        "max": a.max(0).tolist(),
        "min": a.min(0).tolist(),
        "q01": np.quantile(a, 0.01, axis=0).tolist(),
        "q99": np.quantile(a, 0.99, axis=0).tolist(),
        "mask": [True] * 6 + [False],
    }


def normalise_actions(actions: NDArray[np.floating[Any]], stats: Mapping[str, Any]) -> NDArray[np.float64]:
    """Model-space actions ``(..., 7)`` normalised with ``stats`` (step 3 of the module docstring)."""
    a = np.asarray(actions, dtype=np.float64)
    low = np.asarray(stats["q01"], dtype=np.float64)
    high = np.asarray(stats["q99"], dtype=np.float64)
    mask = np.asarray(stats.get("mask", [True] * len(low)), dtype=bool)
    out = np.where(mask, np.clip(2 * (a - low) / (high - low + 1e-8) - 1, -1, 1), a)
    unused = np.asarray(stats["min"], dtype=np.float64) == np.asarray(stats["max"], dtype=np.float64)
    return np.asarray(np.where(unused, 0.0, out), dtype=np.float64)


@dataclass(frozen=True)
class ActionCodec:
    """Writes action chunks as bins or as vocabulary tokens, and builds the matching decoder.

    Args:
        stats: the suite's statistics (:func:`action_statistics`).
        vocab: a tokenizer's token -> id map (``tokenizer.get_vocab()``) to write tokens, or
            ``None`` to write bin indices.
        vocab_size: the tokenizer's base vocabulary size (MolmoAct decodes with Qwen2's 151643).

    Raises:
        ValueError: ``vocab`` misses one of the last 256 ids below ``vocab_size``, or holds a token
            that cannot be written in an action list (a comma, bracket, both quotes, whitespace at
            its ends).
    """

    stats: Mapping[str, Any]
    vocab: Mapping[str, int] | None = None
    vocab_size: int = 151643
    _tokens: dict[int, str] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        tokens: dict[int, str] = {}
        if self.vocab is not None:
            wanted = set(range(self.vocab_size - 256, self.vocab_size))
            for token, index in self.vocab.items():
                if index in wanted:
                    tokens[int(index)] = _written(token)
            missing = sorted(wanted - set(tokens))
            if missing:
                raise ValueError(
                    f"the vocabulary has no token for ids {missing[:5]}{'...' if len(missing) > 5 else ''} "
                    f"(action tokens are the last 256 ids below vocab_size {self.vocab_size})"
                )
        object.__setattr__(self, "_tokens", tokens)

    def digitised(self, model: NDArray[np.floating[Any]]) -> NDArray[np.int64]:
        """``digitize`` values ``1..256`` of model-space actions ``(..., 7)``."""
        normalised = np.clip(normalise_actions(model, self.stats), -1.0, 1.0)
        return np.asarray(np.digitize(normalised, _EDGES), dtype=np.int64)

    def bins(self, model: NDArray[np.floating[Any]]) -> NDArray[np.int64]:
        """The bin indices ``0..254`` a decoder reads for model-space actions ``(..., 7)``."""
        return np.minimum(self.digitised(model) - 1, _LAST_BIN)

    def text(self, model: NDArray[np.floating[Any]]) -> str:
        """A ``(K, 7)`` model-space chunk as ``[[b, ...], ...]``: bins, or tokens with a vocab."""
        if self._tokens:
            ids = self.vocab_size - self.digitised(model)
            rows = [", ".join(self._tokens[int(i)] for i in row) for row in ids.reshape(-1, 7)]
        else:
            rows = [", ".join(str(int(b)) for b in row) for row in self.bins(model).reshape(-1, 7)]
        return "[" + ", ".join(f"[{row}]" for row in rows) + "]"

    def decoder(self) -> ActionDecoder:
        """The :class:`~progress_monitor.ActionDecoder` reading :meth:`text` back (gripper normalised)."""
        stats = {"q01": self.stats["q01"], "q99": self.stats["q99"], "mask": self.stats.get("mask")}
        if self.vocab is not None:
            ids = dict(self.vocab)
            return ActionDecoder.from_norm_stats(
                stats, token_to_id=ids.__getitem__, vocab_size=self.vocab_size
            )
        return ActionDecoder.from_norm_stats(stats, token_to_bin=_as_bin)


def _as_bin(token: str) -> int:
    return int(float(token))


def _written(token: str) -> str:
    """The token as written in a list: bare when it can be, else quoted."""
    if token != token.strip() or not token or any(c in token for c in ",[]"):
        raise ValueError(f"action token {token!r} cannot be written in an action list")
    if not any(c.isspace() or c in "'\"" for c in token):
        return token
    for quote in ("'", '"'):
        if quote not in token:
            return f"{quote}{token}{quote}"
    raise ValueError(f"action token {token!r} holds both quote characters")
