"""Training augmentation: shifted images carry their point labels along; colour jitter; seeding."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import Plan, Point, Subtask, parse_plan
from spr_reference.model.augment import augment_batch, step_generator
from spr_reference.model.config import AugmentConfig
from spr_reference.model.data import ActionStats, Sample
from spr_reference.model.grammar import AnswerSpec, Grammar
from spr_reference.model.tokenizer import SPRTokenizer
from spr_reference.model.train import encode_samples

SIDE = 32


def marked_sample(point: Point, marker: tuple[int, int]) -> Sample:
    image = np.zeros((SIDE, SIDE, 3), dtype=np.uint8)
    image[marker[0], marker[1]] = 255
    plan = Plan(
        count=2,
        subtasks=(Subtask("pick up the cube", point), Subtask("place it", Point(255 - point.x, 3))),
        trajectory=(Point(0, 255), point),
    )
    return Sample(image, "pick the cube", plan, np.zeros((2, 7)))


def encoded(samples: list[Sample]):  # type: ignore[no-untyped-def]
    tok = SPRTokenizer.build(["pick up the cube", "place it", "pick the cube"])
    grammar = Grammar(tok, AnswerSpec(chunk=2))
    stats = ActionStats.fit(np.concatenate([s.actions for s in samples]) + np.arange(7) * 0.1)
    return tok, encode_samples(samples, tok, grammar, stats, "full")


def answer_plan(tok: SPRTokenizer, inputs: torch.Tensor, targets: torch.Tensor, row: int) -> Plan:
    ids = [int(inputs[row, 0]), *(int(t) for t in targets[row] if int(t) != 0)]
    return parse_plan(tok.decode(ids), strict=False)


@settings(max_examples=40, deadline=None)
@given(
    x=st.integers(0, 255),
    y=st.integers(0, 255),
    row=st.integers(4, SIDE - 5),
    col=st.integers(4, SIDE - 5),
    seed=st.integers(0, 10_000),
)
def test_points_move_with_the_image_content(x: int, y: int, row: int, col: int, seed: int) -> None:
    tok, data = encoded([marked_sample(Point(x, y), (row, col))])
    batch = data.batch([0], 16)
    out = augment_batch(batch, AugmentConfig(shift=3), step_generator(seed, 0))
    (new_row,), (new_col,) = np.nonzero(out["images"][0, :, :, 0].numpy() == 255)
    dx, dy = round((new_col - col) * 256 / SIDE), round((new_row - row) * 256 / SIDE)

    def moved(p: Point) -> Point:
        return Point(min(255, max(0, p.x + dx)), min(255, max(0, p.y + dy)))

    before = answer_plan(tok, batch["inputs"], batch["targets"], 0)
    after = answer_plan(tok, out["inputs"], out["targets"], 0)
    assert before.subtasks is not None and after.subtasks is not None
    assert after.count == before.count
    assert [s.description for s in after.subtasks] == [s.description for s in before.subtasks]
    assert [s.point for s in after.subtasks] == [moved(s.point) for s in before.subtasks]
    assert after.trajectory == tuple(moved(p) for p in before.trajectory or ())
    # inputs are the targets one position later: teacher forcing stays consistent
    assert torch.equal(out["inputs"][:, 1:], out["targets"][:, :-1])


def test_no_shift_leaves_the_answer_and_the_same_step_repeats() -> None:
    _, data = encoded([marked_sample(Point(100, 50), (10, 12)), marked_sample(Point(10, 200), (20, 5))])
    batch = data.batch([0, 1], 16)
    config = AugmentConfig(brightness=0.3, contrast=0.3, saturation=0.3)
    a = augment_batch(batch, config, step_generator(3, 7))
    b = augment_batch(batch, config, step_generator(3, 7))
    c = augment_batch(batch, config, step_generator(3, 8))
    assert torch.equal(a["targets"], batch["targets"]) and torch.equal(a["inputs"], batch["inputs"])
    assert torch.equal(a["images"], b["images"])
    assert not torch.equal(a["images"], c["images"])
    assert a["images"].dtype == torch.uint8 and not torch.equal(a["images"], batch["images"])


def test_the_wrist_image_is_augmented_too() -> None:
    wrist = torch.full((2, SIDE, SIDE, 3), 100, dtype=torch.uint8)
    wrist[:, :, : SIDE // 2] = 200
    batch = {"images": wrist.clone(), "wrist": wrist}
    out = augment_batch(batch, AugmentConfig(shift=4, brightness=0.5), step_generator(0, 1))
    assert out["wrist"] is not None and out["wrist"].shape == wrist.shape
    assert not torch.equal(out["wrist"], wrist)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("shift", -1, "greater than or equal to 0"), ("brightness", 1.0, "less than 1")],
)
def test_bad_augment_configs_name_the_field(field: str, value: float, message: str) -> None:
    with pytest.raises(ValueError, match=message) as err:
        AugmentConfig(**{field: value})
    assert field in str(err.value)
