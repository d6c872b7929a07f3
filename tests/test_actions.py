"""ActionDecoder: bins, bin centres and un-normalisation as MolmoAct computes them; config errors."""

from __future__ import annotations

import dataclasses
import math
import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from progress_monitor._actions import BIN_CENTERS, N_BINS, ActionDecoder
from progress_monitor._errors import ConfigError, PlanError
from progress_monitor._parser import parse_plan

VOCAB = 152064  # Qwen2's vocabulary size, as in MolmoAct
Q01 = (-0.9, -0.8, -0.7, -0.1, -0.2, -0.3, -1.0)
Q99 = (0.9, 0.8, 0.7, 0.1, 0.2, 0.3, 1.0)
MASK = (True, True, True, True, True, True, False)


def molmoact_decoder() -> ActionDecoder:
    """Tokens are written as their ids, e.g. ``'151999'``; ``bin = vocab - id - 1``."""
    return ActionDecoder(token_to_id=int, vocab_size=VOCAB, q01=Q01, q99=Q99, mask=MASK)


def test_bin_centres_match_numpy_exactly():
    np = pytest.importorskip("numpy")
    edges = np.linspace(-1.0, 1.0, N_BINS)
    centres = (edges[:-1] + edges[1:]) / 2.0
    assert len(BIN_CENTERS) == 255
    assert tuple(float(c) for c in centres) == BIN_CENTERS


@pytest.mark.parametrize(
    ("raw", "index"), [(-5, 0), (-1, 0), (0, 0), (1, 1), (253, 253), (254, 254), (255, 254), (10**6, 254)]
)
def test_token_to_bin_is_clipped(raw, index):
    assert ActionDecoder(token_to_bin=lambda _: raw).bin_index("t") == index


@pytest.mark.parametrize(
    ("token_id", "index"),
    [(VOCAB, 0), (VOCAB - 1, 0), (VOCAB - 2, 1), (VOCAB - 255, 254), (VOCAB - 256, 254), (0, 254)],
)
def test_token_to_id_follows_molmoact(token_id, index):
    assert ActionDecoder(token_to_id=lambda _: token_id, vocab_size=VOCAB).bin_index("t") == index


def test_decode_without_statistics_returns_bin_centres():
    decoder = ActionDecoder(token_to_bin=int)
    assert decoder.dims is None
    assert decoder.decode([["0", "127", "254"], []]) == ((BIN_CENTERS[0], 0.0, BIN_CENTERS[254]), ())


def test_mask_leaves_dimensions_normalised():
    decoder = ActionDecoder(token_to_bin=int, q01=(0.0, 0.0), q99=(10.0, 10.0), mask=(True, False))
    assert decoder.decode_row(["254", "254"]) == (0.5 * (BIN_CENTERS[254] + 1.0) * 10.0, BIN_CENTERS[254])


@given(st.lists(st.integers(-3, 260), min_size=7, max_size=7))
def test_values_match_molmoact_formula(bins):
    np = pytest.importorskip("numpy")
    ids = [VOCAB - b - 1 for b in bins]
    edges = np.linspace(-1.0, 1.0, N_BINS)
    centres = (edges[:-1] + edges[1:]) / 2.0
    discretized = np.clip(VOCAB - np.asarray(ids) - 1, 0, centres.shape[0] - 1)
    normalized = centres[discretized]
    q01, q99 = np.asarray(Q01), np.asarray(Q99)
    expected = np.where(np.asarray(MASK), 0.5 * (normalized + 1.0) * (q99 - q01) + q01, normalized)
    assert molmoact_decoder().decode_row([str(i) for i in ids]) == tuple(float(v) for v in expected)


@given(st.lists(st.lists(st.integers(0, 254), min_size=7, max_size=7), max_size=8))
def test_values_stay_within_the_quantiles(rows):
    decoded = molmoact_decoder().decode([[str(VOCAB - b - 1) for b in row] for row in rows])
    for row in decoded:
        for value, low, high in zip(row, Q01, Q99, strict=True):
            assert low <= value <= high
            assert math.isfinite(value)


def test_parse_plan_decodes_a_molmoact_chunk():
    tokens = [[f"'{VOCAB - b - 1}'" for b in (0, 127, 254, 0, 127, 254, 0)]] * 8
    text = "the action that the robot should take is [" + ", ".join(f"[{', '.join(r)}]" for r in tokens) + "]"
    plan = parse_plan(text, action_decoder=molmoact_decoder())
    assert plan.actions is not None
    assert len(plan.actions) == 8
    first = 0.5 * (BIN_CENTERS[0] + 1.0) * (0.9 - -0.9) + -0.9
    third = 0.5 * (BIN_CENTERS[254] + 1.0) * (0.7 - -0.7) + -0.7
    assert plan.actions[0][:3] == (first, 0.5 * (0.0 + 1.0) * (0.8 - -0.8) + -0.8, third)
    assert plan.actions[0][6] == BIN_CENTERS[0]


def test_from_norm_stats_keeps_the_gripper_normalised():
    stats = {"q01": list(Q01), "q99": list(Q99), "mask": [True] * 7}
    decoder = ActionDecoder.from_norm_stats(stats, token_to_id=int, vocab_size=VOCAB)
    assert decoder == molmoact_decoder()
    assert (
        ActionDecoder.from_norm_stats(stats, token_to_bin=int, gripper_normalised=False).mask == (True,) * 7
    )


def test_numpy_statistics_are_accepted():
    np = pytest.importorskip("numpy")
    decoder = ActionDecoder(
        token_to_bin=int, q01=np.zeros(2), q99=np.ones(2, dtype=np.float32), mask=np.array([True, False])
    )
    assert decoder.q01 == (0.0, 0.0)
    assert decoder.mask == (True, False)


def test_decoders_are_frozen():
    decoder = molmoact_decoder()
    with pytest.raises(dataclasses.FrozenInstanceError):
        decoder.vocab_size = 5  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({}, "token_to_bin: give exactly one of token_to_bin or token_to_id, actual value: None"),
        (
            {"token_to_bin": int, "token_to_id": int, "vocab_size": 5},
            "token_to_bin: give exactly one of token_to_bin or token_to_id, actual value: <class 'int'>",
        ),
        ({"token_to_bin": 3}, "token_to_bin: must be callable, actual value: 3"),
        ({"token_to_id": "x", "vocab_size": 5}, "token_to_id: must be callable, actual value: 'x'"),
        ({"token_to_id": int}, "vocab_size: must be a positive integer with token_to_id, actual value: None"),
        (
            {"token_to_id": int, "vocab_size": 0},
            "vocab_size: must be a positive integer with token_to_id, actual value: 0",
        ),
        (
            {"token_to_id": int, "vocab_size": True},
            "vocab_size: must be a positive integer with token_to_id, actual value: True",
        ),
        (
            {"token_to_bin": int, "vocab_size": 5},
            "vocab_size: is only used with token_to_id, actual value: 5",
        ),
        ({"token_to_bin": int, "q01": (0.0,)}, "q99: q01 and q99 must be given together, actual value: None"),
        ({"token_to_bin": int, "q99": (0.0,)}, "q01: q01 and q99 must be given together, actual value: None"),
        ({"token_to_bin": int, "mask": (True,)}, "mask: needs q01 and q99, actual value: (True,)"),
        ({"token_to_bin": int, "q01": (), "q99": ()}, "q01: must not be empty, actual value: ()"),
        (
            {"token_to_bin": int, "q01": "ab", "q99": (0.0,)},
            "q01: must be a sequence of numbers, actual value: 'ab'",
        ),
        (
            {"token_to_bin": int, "q01": 1.0, "q99": (0.0,)},
            "q01: must be a sequence of numbers, actual value: 1.0",
        ),
        (
            {"token_to_bin": int, "q01": ("a",), "q99": (0.0,)},
            "q01: must be a sequence of numbers, actual value: ('a',)",
        ),
        (
            {"token_to_bin": int, "q01": (0.0, math.nan), "q99": (1.0, 1.0)},
            "q01[1]: must be finite, actual value: nan",
        ),
        (
            {"token_to_bin": int, "q01": (0.0,), "q99": (math.inf,)},
            "q99[0]: must be finite, actual value: inf",
        ),
        (
            {"token_to_bin": int, "q01": (0.0,), "q99": (1.0, 2.0)},
            "q99: must have the same length as q01 (1), actual value: (1.0, 2.0)",
        ),
        (
            {"token_to_bin": int, "q01": (0.0, 2.0), "q99": (1.0, 1.5)},
            "q99[1]: must be >= q01[1] (2.0), actual value: 1.5",
        ),
        (
            {"token_to_bin": int, "q01": (0.0,), "q99": (1.0,), "mask": (True, False)},
            "mask: must have the same length as q01 (1), actual value: (True, False)",
        ),
        (
            {"token_to_bin": int, "q01": (0.0,), "q99": (1.0,), "mask": ("yes",)},
            "mask[0]: must be a bool, actual value: 'yes'",
        ),
        (
            {"token_to_bin": int, "q01": (0.0,), "q99": (1.0,), "mask": (2,)},
            "mask[0]: must be a bool, actual value: 2",
        ),
        (
            {"token_to_bin": int, "q01": (0.0,), "q99": (1.0,), "mask": True},
            "mask: must be a sequence of bools, actual value: True",
        ),
    ],
)
def test_config_errors(kwargs, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        ActionDecoder(**kwargs)


def test_equal_quantiles_are_allowed():
    decoder = ActionDecoder(token_to_bin=int, q01=(0.5,), q99=(0.5,))
    assert decoder.decode_row(["17"]) == (0.5,)


@pytest.mark.parametrize(
    ("stats", "message"),
    [
        ([1, 2], "stats: must be a mapping with q01 and q99, actual value: [1, 2]"),
        ({"q01": [0.0]}, "stats.q99: is missing, actual value: None"),
        ({"q01": [0.0], "q99": [1.0], "mask": 1}, "mask: must be a sequence of bools, actual value: 1"),
    ],
)
def test_from_norm_stats_errors(stats, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        ActionDecoder.from_norm_stats(stats, token_to_bin=int)


@pytest.mark.parametrize(
    ("lookup", "message"),
    [
        ({}.__getitem__, "token_to_bin failed on action token 'x': KeyError('x')"),
        (
            int,
            "token_to_bin failed on action token 'x': "
            "ValueError(\"invalid literal for int() with base 10: 'x'\")",
        ),
        (
            lambda _: 1.5,
            "token_to_bin failed on action token 'x': "
            "TypeError(\"'float' object cannot be interpreted as an integer\")",
        ),
    ],
)
def test_unknown_tokens(lookup, message):
    with pytest.raises(PlanError, match=re.escape(message)):
        ActionDecoder(token_to_bin=lookup).bin_index("x")


def test_rows_of_the_wrong_width():
    with pytest.raises(
        PlanError, match=re.escape("an action must have 7 values (the length of q01), actual length: 6")
    ):
        molmoact_decoder().decode_row(["1"] * 6)


# --- issue 14 item 8: MolmoAct's unknown-token policy, vocab_size and the norm_stats layout -------

QWEN2_VOCAB_SIZE = 151643  # Qwen2Tokenizer.from_pretrained("Qwen/Qwen2-7B").vocab_size


@pytest.mark.parametrize(
    ("lookup", "kind"),
    [
        ({}.__getitem__, "token_to_bin"),
        (lambda token: None, "token_to_id"),  # HF convert_tokens_to_ids without an unknown token
        ({}.__getitem__, "token_to_id"),
    ],
)
def test_unknown_tokens_become_bin_0_with_on_unknown_bin0(lookup, kind):
    extra = {"vocab_size": QWEN2_VOCAB_SIZE} if kind == "token_to_id" else {}
    lenient = ActionDecoder(**{kind: lookup}, **extra, on_unknown="bin0")
    assert lenient.bin_index("x") == 0
    with pytest.raises(PlanError, match=re.escape(f"{kind} ")):
        ActionDecoder(**{kind: lookup}, **extra).bin_index("x")


def test_on_unknown_is_checked_and_passed_by_from_norm_stats():
    with pytest.raises(
        ConfigError, match=re.escape("on_unknown: must be 'raise' or 'bin0', actual value: 'zero'")
    ):
        ActionDecoder(token_to_bin=int, on_unknown="zero")  # type: ignore[arg-type]
    stats = {"q01": [-1.0, -1.0], "q99": [1.0, 1.0]}
    decoder = ActionDecoder.from_norm_stats(stats, token_to_bin={}.__getitem__, on_unknown="bin0")
    assert decoder.decode_row(["?", "?"]) == (BIN_CENTERS[0], BIN_CENTERS[0])


def test_the_unk_id_of_qwen2_is_bin_0_under_molmoacts_rule():
    # Qwen2's convert_tokens_to_ids maps an unknown token to <|endoftext|> = 151643 = vocab_size.
    decoder = ActionDecoder(token_to_id=lambda token: QWEN2_VOCAB_SIZE, vocab_size=QWEN2_VOCAB_SIZE)
    assert decoder.bin_index("unknown") == 0


@pytest.mark.parametrize(
    ("vocab_size", "error"),
    [
        (QWEN2_VOCAB_SIZE, 0.0),
        (QWEN2_VOCAB_SIZE + 3, 3 * 2 / 255),  # len(tokenizer) with Qwen2's 3 special tokens
    ],
)
def test_vocab_size_offsets(vocab_size, error):
    true_id = QWEN2_VOCAB_SIZE - 1 - 100  # bin 100 under the base vocabulary size
    decoder = ActionDecoder(token_to_id=lambda token: true_id, vocab_size=vocab_size)
    got = decoder.decode_row(["t"])[0]
    assert got - BIN_CENTERS[100] == pytest.approx(error)


def test_from_norm_stats_reads_a_dataset_entry_and_names_the_whole_dict():
    entry = {"action": {"q01": [0.0, 0.0], "q99": [2.0, 2.0], "mask": [True, True]}, "num_transitions": 9}
    decoder = ActionDecoder.from_norm_stats(entry, token_to_bin=int)
    assert decoder.q01 == (0.0, 0.0) and decoder.mask == (True, False)
    whole = {"libero_object_no_noops_modified": entry}
    message = (
        "stats.q01: is missing; these look like the whole norm_stats (one entry per dataset): "
        "pass norm_stats[unnorm_key]['action'], actual value: ['libero_object_no_noops_modified']"
    )
    with pytest.raises(ConfigError, match=re.escape(message)):
        ActionDecoder.from_norm_stats(whole, token_to_bin=int)
