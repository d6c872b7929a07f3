"""Samples and labels: action binning, variant targets, config spellings."""

from __future__ import annotations

import numpy as np
import pytest

from progress_monitor import ActionDecoder, Plan, Point, Subtask
from spr_reference.model.config import TrainConfig
from spr_reference.model.data import ActionStats, variant_plan
from spr_reference.model.errors import ModelError

PLAN = Plan(
    count=2,
    subtasks=(Subtask("pick up the cube", Point(100, 100)), Subtask("lift it", Point(100, 40))),
    trajectory=(Point(0, 0), Point(50, 50), Point(100, 100)),
)


def test_bins_decode_back_within_half_a_bin() -> None:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.5, 0.5, size=(200, 7))
    actions[:, 6] = rng.choice([-1.0, 1.0], size=200)
    stats = ActionStats.fit(actions)
    decoder = ActionDecoder(token_to_bin=int, q01=stats.q01, q99=stats.q99, mask=stats.mask)
    inside = actions[np.all((actions[:, :6] >= stats.q01[:6]) & (actions[:, :6] <= stats.q99[:6]), axis=1)]
    bins = stats.to_bins(inside)
    back = np.array([decoder.decode_bins(row) for row in bins.tolist()])
    half_bin = (np.array(stats.q99) - np.array(stats.q01)) / 255 / 2
    assert np.all(np.abs(back[:, :6] - inside[:, :6]) <= half_bin[:6] + 1e-12)
    assert set(bins[:, 6].tolist()) <= {0, 254}  # the gripper stays normalised: -1 and +1


@pytest.mark.parametrize(
    ("variant", "fields"),
    [("full", {"count", "subtasks", "trajectory"}), ("no_rewind", {"count", "subtasks", "trajectory"}),
     ("no_semantics", {"count", "subtasks", "trajectory"}), ("baseline", {"trajectory"})],
)  # fmt: skip
def test_variant_targets(variant: str, fields: set[str]) -> None:
    target = variant_plan(PLAN, variant)
    assert target.present == fields
    if variant == "no_semantics":
        assert all(s.description is None for s in target.subtasks)
    if variant == "baseline":  # straight to the final goal, as many points as the curated one
        assert target.trajectory == (Point(0, 0), Point(50, 20), Point(100, 40))


def test_unknown_variant() -> None:
    with pytest.raises(ModelError, match="variant must be one of"):
        variant_plan(PLAN, "nope")


def test_the_curation_spelling_of_variants_is_accepted() -> None:
    assert TrainConfig(variant="no-semantics").variant == "no_semantics"
    assert TrainConfig(variant="no-rewind").model_for_variant().answer.subtasks == "goals"
