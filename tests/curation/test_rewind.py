"""Rewind data: reversed first subtask, negated deltas, gripper held open, labels toward the start."""

from __future__ import annotations

import re

import numpy as np
import pytest

from progress_monitor import REWIND_INSTRUCTION, Point, ReverseReplay
from spr_reference.curation import CurationPipeline, RewindDataConfig, reverse_actions

from .synthetic import synthetic_episode


@pytest.mark.parametrize("end", [0, 1, 5])
def test_reverse_actions_negate_the_move_into_each_frame(end: int) -> None:
    rng = np.random.default_rng(end)
    actions = np.c_[rng.uniform(-1, 1, (8, 6)), np.r_[-np.ones(5), np.ones(3)]]
    out = reverse_actions(actions, end, RewindDataConfig())
    assert out.shape == (end + 1, 7)
    for i in range(end):
        np.testing.assert_array_equal(out[i, :6], -actions[end - i - 1, :6])
    np.testing.assert_array_equal(out[end, :6], 0.0)  # at the start there is nothing to undo
    assert (out[:, 6] == -1.0).all()


def test_reverse_gripper_option_keeps_reversed_commands() -> None:
    actions = np.c_[np.zeros((6, 6)), [-1, -1, -1, 1, 1, 1]]
    out = reverse_actions(actions, 3, RewindDataConfig(gripper="reverse"))
    assert out[:, 6].tolist() == [1, -1, -1, -1]


def test_hold_gripper_option_holds_the_last_forward_command() -> None:
    actions = np.c_[np.zeros((6, 6)), [-1, -1, -1, 1, 1, 1]]
    assert reverse_actions(actions, 3, RewindDataConfig(gripper="hold"))[:, 6].tolist() == [-1] * 4
    assert reverse_actions(actions, 4, RewindDataConfig(gripper="hold"))[:, 6].tolist() == [1] * 5


@pytest.mark.parametrize("gripper", ["open", "reverse", "hold"])
def test_rewind_data_reverses_motion_as_the_core_reverse_replay_does(gripper: str) -> None:
    """Curation and ReverseReplay share one reversal: the deltas of the moves into the frames shown."""
    rng = np.random.default_rng(3)
    actions = np.c_[rng.uniform(-1, 1, (8, 6)), rng.choice([-1.0, 1.0], 8)]
    replay = ReverseReplay(horizon=5, gripper="hold")
    replay.record(actions[:5])
    out = reverse_actions(actions, 5, RewindDataConfig(gripper=gripper))  # type: ignore[arg-type]
    np.testing.assert_array_equal(out[:-1, :6], np.array(replay.recovery_actions())[:, :6])
    if gripper == "hold":
        np.testing.assert_array_equal(out[:, 6], replay.recovery_actions()[0][6])


def test_an_unknown_gripper_mode_is_refused() -> None:
    with pytest.raises(
        ValueError, match=re.escape("gripper must be one of 'hold', 'reverse', 'open', actual value: 'shut'")
    ):
        RewindDataConfig(gripper="shut")  # type: ignore[arg-type]


def test_rewind_records() -> None:
    ep = synthetic_episode(1, n_goals=2)
    curated = CurationPipeline().curate(ep)
    first_end = curated.segments[0].end
    rewind = [r for r in curated.records() if r.kind == "rewind"]
    assert [r.frame for r in rewind] == list(range(first_end, -1, -1))
    assert {r.instruction for r in rewind} == {REWIND_INSTRUCTION}
    start = Point(*curated.points[0])
    for r in rewind:
        assert r.plan.count == 4  # every subtask is still ahead
        assert r.plan.trajectory[0] == Point(*curated.points[r.frame])
        assert r.plan.trajectory[-1] == start  # leads back to the initial position
    assert rewind[-1].plan.trajectory == (start,)


def test_no_rewind_without_subtasks_or_when_disabled() -> None:
    ep = synthetic_episode(2)
    assert all(r.kind == "forward" for r in CurationPipeline(rewind=None).curate(ep).records())
    flat = synthetic_episode(2, n_goals=0, tail=10)
    assert CurationPipeline().curate(flat).rewind is None
