"""Decoding of action tokens to continuous actions, the way MolmoAct and OpenVLA do it.

A discrete-action policy writes each action dimension as one of 256 bins of ``[-1, 1]``. To turn
a token back into a number: map the token to its bin index (``0..254``), take the centre of that
bin (the midpoint of two consecutive edges of ``linspace(-1, 1, 256)``), then un-normalise the
dimension with its dataset quantiles: ``0.5 * (a + 1) * (q99 - q01) + q01``. Dimensions whose
mask entry is ``False`` (usually the gripper) stay normalised.

No tokenizer is imported: the token-to-bin step is a callable you pass in.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final, Literal, cast

from progress_monitor._errors import ConfigError, PlanError

__all__ = ["BIN_CENTERS", "N_BINS", "ActionDecoder"]

N_BINS: Final = 256
"""Number of bin edges in ``[-1, 1]``; there are ``N_BINS - 1`` bins (indices ``0..254``)."""


def _bin_centers() -> tuple[float, ...]:
    # Computed exactly as numpy.linspace(-1, 1, 256) does, so the centres match MolmoAct bit for bit.
    step = 2.0 / (N_BINS - 1)
    edges = [i * step - 1.0 for i in range(N_BINS)]
    edges[-1] = 1.0
    return tuple((edges[i] + edges[i + 1]) / 2.0 for i in range(N_BINS - 1))


BIN_CENTERS: Final = _bin_centers()
"""Centre of each bin, ``BIN_CENTERS[b]`` for ``b`` in ``0..254``."""
_LAST_BIN: Final = len(BIN_CENTERS) - 1
_CALLABLE_ERRORS: Final = (LookupError, ValueError, TypeError, ArithmeticError)


def _is_sequence(values: object) -> bool:
    # numpy arrays are not ``Sequence`` subclasses but are welcome here.
    if isinstance(values, (str, bytes)):
        return False
    return isinstance(values, Sequence) or (hasattr(values, "__len__") and hasattr(values, "__iter__"))


def _float_tuple(name: str, values: Any) -> tuple[float, ...]:
    if not _is_sequence(values):
        raise ConfigError(name, values, "must be a sequence of numbers")
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ConfigError(name, values, "must be a sequence of numbers") from None
    if not out:
        raise ConfigError(name, out, "must not be empty")
    for i, v in enumerate(out):
        if not math.isfinite(v):
            raise ConfigError(f"{name}[{i}]", v, "must be finite")
    return out


@dataclass(frozen=True, slots=True)
class ActionDecoder:
    """Turns action token rows into float rows: token -> bin -> bin centre -> un-normalised value.

    Give exactly one way to find a token's bin:

    - ``token_to_bin(token) -> int``: the bin index directly (clipped to ``0..254``), or
    - ``token_to_id(token) -> int`` and ``vocab_size``: MolmoAct's rule,
      ``bin = vocab_size - id - 1`` clipped to ``0..254`` (the last vocabulary id is bin 0).
      ``vocab_size`` is the *base* tokenizer's ``tokenizer.vocab_size`` (151643 for Qwen2-7B), as in
      MolmoAct's and SPR's ``parse_action``: not ``len(tokenizer)`` (151646 with Qwen2's special
      tokens: every bin 3 off, 0.0235 in normalised units) nor the model config's ``vocab_size``
      (152064: 421 bins off, clipped to the far end of the range, about 2 off).

    Without ``q01``/``q99`` the decoder returns normalised values in ``(-1, 1)`` for rows of any
    width. With them, every row must have ``len(q01)`` values, and dimension ``d`` is
    un-normalised when ``mask[d]`` is true (``mask`` defaults to all true). Values are computed
    in float64; MolmoAct casts its statistics to float32 first, so results can differ from its
    own in the 7th significant digit.

    **Unknown tokens.** A callable that raises ``LookupError``, ``ValueError``, ``TypeError`` or
    ``ArithmeticError``, or returns ``None`` (HF ``convert_tokens_to_ids`` without an unknown
    token), marks an unknown token. With ``on_unknown="raise"`` (the default) :meth:`bin_index`
    raises :class:`~progress_monitor.PlanError` and
    :func:`~progress_monitor.parse_plan` reports a ``PlanParseError`` on ``"actions"``.
    With ``on_unknown="bin0"`` the token decodes as bin 0, as MolmoAct does (it replaces an
    unknown id by ``vocab_size``: ``vocab_size - vocab_size - 1`` clipped to 0). Note that
    Qwen2's own ``convert_tokens_to_ids`` maps an unknown token to ``<|endoftext|>`` (151643 =
    ``vocab_size``), which the rule already sends to bin 0 under either setting. Invalid
    configuration raises :class:`~progress_monitor.ConfigError`.

    Args:
        token_to_bin: maps a token string to its bin index.
        token_to_id: maps a token string to its vocabulary id (needs ``vocab_size``).
        vocab_size: the tokenizer's vocabulary size, for ``token_to_id``.
        q01: per-dimension 1st percentile of the training actions.
        q99: per-dimension 99th percentile; ``q99[d] >= q01[d]``.
        mask: per-dimension flag, true where the value is un-normalised.
        on_unknown: ``"raise"`` (reject an unknown token) or ``"bin0"`` (MolmoAct's behaviour).

    Example:
        >>> decoder = ActionDecoder(token_to_bin=int, q01=(-0.5, 0.0), q99=(0.5, 1.0),
        ...                         mask=(True, False))
        >>> decoder.decode([["0", "254"]])
        ((-0.4980392156862745, 0.996078431372549),)
    """

    token_to_bin: Callable[[str], int] | None = None
    token_to_id: Callable[[str], int] | None = None
    vocab_size: int | None = None
    q01: Sequence[float] | None = None
    q99: Sequence[float] | None = None
    mask: Sequence[bool] | None = None
    on_unknown: Literal["raise", "bin0"] = "raise"

    def __post_init__(self) -> None:
        self._check_lookup()
        if self.on_unknown not in ("raise", "bin0"):
            raise ConfigError("on_unknown", self.on_unknown, "must be 'raise' or 'bin0'")
        if (self.q01 is None) != (self.q99 is None):
            missing = "q99" if self.q99 is None else "q01"
            raise ConfigError(missing, None, "q01 and q99 must be given together")
        if self.q01 is None or self.q99 is None:
            if self.mask is not None:
                raise ConfigError("mask", self.mask, "needs q01 and q99")
            return
        q01 = _float_tuple("q01", self.q01)
        q99 = _float_tuple("q99", self.q99)
        if len(q99) != len(q01):
            raise ConfigError("q99", q99, f"must have the same length as q01 ({len(q01)})")
        for i, (low, high) in enumerate(zip(q01, q99, strict=True)):
            if high < low:
                raise ConfigError(f"q99[{i}]", high, f"must be >= q01[{i}] ({low})")
        object.__setattr__(self, "q01", q01)
        object.__setattr__(self, "q99", q99)
        object.__setattr__(self, "mask", self._checked_mask(len(q01)))

    def _check_lookup(self) -> None:
        if (self.token_to_bin is None) == (self.token_to_id is None):
            raise ConfigError(
                "token_to_bin", self.token_to_bin, "give exactly one of token_to_bin or token_to_id"
            )
        if self.token_to_bin is not None:
            if not callable(self.token_to_bin):
                raise ConfigError("token_to_bin", self.token_to_bin, "must be callable")
            if self.vocab_size is not None:
                raise ConfigError("vocab_size", self.vocab_size, "is only used with token_to_id")
            return
        if not callable(self.token_to_id):
            raise ConfigError("token_to_id", self.token_to_id, "must be callable")
        size = self.vocab_size
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ConfigError("vocab_size", size, "must be a positive integer with token_to_id")

    def _checked_mask(self, dims: int) -> tuple[bool, ...]:
        if self.mask is None:
            return (True,) * dims
        if not _is_sequence(self.mask):
            raise ConfigError("mask", self.mask, "must be a sequence of bools")
        flags = tuple(self.mask)
        if len(flags) != dims:
            raise ConfigError("mask", flags, f"must have the same length as q01 ({dims})")
        for i, flag in enumerate(flags):
            if isinstance(flag, (str, bytes, float)) or flag not in (0, 1):
                raise ConfigError(f"mask[{i}]", flag, "must be a bool")
        return tuple(bool(flag) for flag in flags)

    @classmethod
    def from_norm_stats(
        cls,
        stats: Mapping[str, Any],
        *,
        token_to_bin: Callable[[str], int] | None = None,
        token_to_id: Callable[[str], int] | None = None,
        vocab_size: int | None = None,
        gripper_normalised: bool = True,
        on_unknown: Literal["raise", "bin0"] = "raise",
    ) -> ActionDecoder:
        """A decoder from a MolmoAct/OpenVLA action statistics dict (``q01``, ``q99``, ``mask``).

        MolmoAct and SPR keep their statistics in the model config as ``norm_stats``, one entry per
        dataset (the ``unnorm_key``, e.g. ``"libero_object_no_noops_modified"``), each holding
        ``{"action": {"q01": [...], "q99": [...], "mask": [...], "mean": ..., "std": ..., "min": ...,
        "max": ...}, "proprio": {...}, "num_transitions": ..., "num_trajectories": ...}``. Pass
        ``norm_stats[unnorm_key]["action"]``, or ``norm_stats[unnorm_key]`` (its ``"action"`` entry
        is taken); only ``q01``, ``q99`` and the optional ``mask`` are read.

        Args:
            stats: the ``"action"`` entry of a dataset's ``norm_stats`` (or the dataset's entry).
            token_to_bin: see :class:`ActionDecoder`.
            token_to_id: see :class:`ActionDecoder`.
            vocab_size: see :class:`ActionDecoder`.
            gripper_normalised: leave the last dimension normalised, as MolmoAct always does.
            on_unknown: see :class:`ActionDecoder`.

        Example:
            >>> stats = {"q01": [-1.0, -1.0], "q99": [1.0, 1.0]}
            >>> ActionDecoder.from_norm_stats(stats, token_to_bin=int).mask
            (True, False)
        """
        if not isinstance(stats, Mapping):
            raise ConfigError("stats", stats, "must be a mapping with q01 and q99")
        if "q01" not in stats and isinstance(stats.get("action"), Mapping):
            stats = stats["action"]
        for key in ("q01", "q99"):
            if key not in stats:
                if stats and all(isinstance(v, Mapping) and "action" in v for v in stats.values()):
                    raise ConfigError(
                        f"stats.{key}",
                        sorted(map(str, stats)),
                        "is missing; these look like the whole norm_stats (one entry per dataset): "
                        "pass norm_stats[unnorm_key]['action']",
                    )
                raise ConfigError(f"stats.{key}", None, "is missing")
        q01 = _float_tuple("q01", stats["q01"])
        raw_mask = stats.get("mask")
        if raw_mask is not None and not _is_sequence(raw_mask):
            raise ConfigError("mask", raw_mask, "must be a sequence of bools")
        mask = [True] * len(q01) if raw_mask is None else list(raw_mask)
        if gripper_normalised and mask:
            mask[-1] = False
        return cls(
            token_to_bin=token_to_bin,
            token_to_id=token_to_id,
            vocab_size=vocab_size,
            q01=q01,
            q99=stats["q99"],
            mask=mask,
            on_unknown=on_unknown,
        )

    @property
    def dims(self) -> int | None:
        """Width of every decoded row, or ``None`` when rows may have any width (no statistics)."""
        return None if self.q01 is None else len(self.q01)

    def bin_index(self, token: str) -> int:
        """The bin index (``0..254``) of one token; raises ``PlanError`` for an unknown token.

        Example:
            >>> ActionDecoder(token_to_id=lambda t: 1000 - int(t), vocab_size=1000).bin_index("3")
            2
        """
        try:
            if self.token_to_bin is not None:
                raw = _call(self.token_to_bin, "token_to_bin", token)
            else:
                # Both set: __post_init__ checked it.
                lookup = cast("Callable[[str], int]", self.token_to_id)
                raw = cast(int, self.vocab_size) - _call(lookup, "token_to_id", token) - 1
        except PlanError:
            if self.on_unknown == "bin0":
                return 0
            raise
        return 0 if raw < 0 else min(raw, _LAST_BIN)

    def decode_bins(self, bins: Sequence[int]) -> tuple[float, ...]:
        """Bin indices (clipped to ``0..254``) of one action to its values.

        Example:
            >>> ActionDecoder(token_to_bin=int).decode_bins([0, 127, 254])
            (-0.996078431372549, 0.0, 0.996078431372549)
        """
        normalised = [BIN_CENTERS[0 if b < 0 else min(b, _LAST_BIN)] for b in bins]
        if self.q01 is None or self.q99 is None or self.mask is None:
            return tuple(normalised)
        if len(normalised) != len(self.q01):
            raise PlanError(
                f"an action must have {len(self.q01)} values (the length of q01), "
                f"actual length: {len(normalised)}"
            )
        return tuple(
            0.5 * (a + 1.0) * (high - low) + low if unnormalise else a
            for a, low, high, unnormalise in zip(normalised, self.q01, self.q99, self.mask, strict=True)
        )

    def decode_row(self, tokens: Sequence[str]) -> tuple[float, ...]:
        """The values of one action, from its tokens."""
        return self.decode_bins([self.bin_index(token) for token in tokens])

    def decode(self, rows: Sequence[Sequence[str]]) -> tuple[tuple[float, ...], ...]:
        """The values of an action chunk, one row of tokens per action."""
        return tuple(self.decode_row(row) for row in rows)


def _call(lookup: Callable[[str], int], name: str, token: str) -> int:
    try:
        value = lookup(token)
    except _CALLABLE_ERRORS as err:
        raise PlanError(f"{name} failed on action token {token!r}: {err!r}") from None
    if value is None:
        raise PlanError(f"{name} returned None for action token {token!r} (an unknown token)")
    try:
        return operator.index(value)
    except TypeError as err:
        raise PlanError(f"{name} failed on action token {token!r}: {err!r}") from None
