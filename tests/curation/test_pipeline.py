"""The whole pipeline on synthetic episodes: every record's text parses back to its labels."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import parse_plan
from progress_monitor._plan import description_problem
from spr_reference.curation import (
    CurationError,
    CurationPipeline,
    DemoEpisode,
    GoalSpec,
    LabelConfig,
    TaskStructure,
)

from .synthetic import synthetic_episode


@settings(max_examples=25, deadline=None)
@given(
    st.integers(0, 10_000),
    st.integers(1, 3),
    st.integers(5, 14),
    st.sampled_from(["full", "no-semantics", "baseline"]),
    st.integers(1, 10),
    st.booleans(),
)
def test_every_record_parses_back_to_its_labels(
    seed: int, n_goals: int, phase: int, variant: str, chunk: int, text_actions: bool
) -> None:
    ep = synthetic_episode(seed, n_goals=n_goals, frames_per_phase=phase)
    pipeline = CurationPipeline(labels=LabelConfig(chunk=chunk, variant=variant, text_actions=text_actions))  # type: ignore[arg-type]
    records = pipeline.curate(ep).records()
    assert len(records) == ep.length + phase + 1  # forward frames + frames first_end..0 rewound
    for rec in records:
        assert parse_plan(rec.text) == rec.plan
        assert 1 <= len(rec.plan.trajectory) <= 5
        assert all(0 <= v <= 255 for p in rec.plan.trajectory for v in p)
        if variant == "baseline":
            assert rec.plan.count is None and rec.plan.subtasks is None
        else:
            assert rec.plan.count == len(rec.plan.subtasks)
            for sub in rec.plan.subtasks:
                assert (sub.description is None) == (variant == "no-semantics")
                assert sub.description is None or description_problem(sub.description) is None
    forward = [r.plan.count for r in records if r.kind == "forward"]
    if variant != "baseline":
        assert forward == sorted(forward, reverse=True)


def test_full_record_text() -> None:
    ep = synthetic_episode(0, n_goals=1, frames_per_phase=6, tail=6)
    rec = CurationPipeline(labels=LabelConfig(text_actions=False)).curate(ep).records()[0]
    assert re.fullmatch(
        r"The number of subtasks is 2\. The subtask goals are: pick up the object 0 at \[\d+, \d+\] and "
        r"place it on the target 0 at \[\d+, \d+\]\. The trajectory of the end effector "
        r"in the first image is "
        r"\[(\[\d+, \d+\](, )?){5}\]\.",
        rec.text,
    )


def test_baseline_trajectory_leads_to_the_final_goal() -> None:
    ep = synthetic_episode(4, n_goals=2)
    curated = CurationPipeline(labels=LabelConfig(variant="baseline")).curate(ep)
    final = tuple(curated.points[curated.segments[-1].end])
    for rec in curated.records():
        if rec.kind == "forward" and rec.frame <= curated.segments[-1].end:
            assert tuple(rec.plan.trajectory[-1]) == final


def test_outlier_in_the_track_does_not_reach_the_labels() -> None:
    ep = synthetic_episode(5, n_goals=1)
    clean = CurationPipeline().curate(ep)
    pixels = ep.grip_pixels.copy()
    pixels[7] += 120
    dirty = CurationPipeline().curate(DemoEpisode(**{**ep.__dict__, "grip_pixels": pixels}))
    assert np.abs(dirty.points - clean.points).max() <= 1


def test_errors_name_the_demo() -> None:
    ep = DemoEpisode(
        "demo_5",
        "put it down",
        np.c_[np.zeros((20, 6)), [-1] * 10 + [1] * 10],
        grip_pixels=np.zeros((20, 2)),
        task=TaskStructure((GoalSpec("on", "a", "b"), GoalSpec("on", "c", "d"))),
    )
    with pytest.raises(CurationError, match=re.escape("demo 'demo_5': found 2 subtasks (grasp@10, hold@19)")):
        CurationPipeline().curate(ep)
    with pytest.raises(
        CurationError, match=re.escape("demo 'demo_5': gripper track: the gripper track has no valid frame")
    ):
        CurationPipeline().curate(
            DemoEpisode("demo_5", "go", np.zeros((4, 7)), grip_pixels=np.full((4, 2), np.nan))
        )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"actions": np.zeros((4, 6))},
            "demo 'd': actions must have shape (T, 7) with T >= 1, actual shape: (4, 6)",
        ),
        (
            {"actions": np.zeros((0, 7))},
            "demo 'd': actions must have shape (T, 7) with T >= 1, actual shape: (0, 7)",
        ),
        (
            {"grip_pixels": np.zeros((3, 2))},
            "demo 'd': grip_pixels must have 4 frames (one per action), actual: 3",
        ),
        ({"gripper": np.array([0, 0, np.inf, 0])}, "demo 'd', frame 2: gripper is not finite"),
        ({"instruction": " "}, "demo 'd': instruction must be a non-empty string, actual value: ' '"),
        ({"grip_positions": np.zeros((4, 3))}, "demo 'd': grip_positions need a camera to project them"),
        ({"frames": np.zeros((4, 8, 8, 3))}, "demo 'd': frames must be a (T, H, W, 3) uint8 array"),
    ],
)
def test_episode_validation(kwargs: dict[str, object], message: str) -> None:
    base = {"demo_id": "d", "instruction": "go", "actions": np.zeros((4, 7))}
    with pytest.raises(CurationError, match=re.escape(message)):
        DemoEpisode(**{**base, **kwargs})  # type: ignore[arg-type]


def test_chunk_stays_in_the_record_without_text_actions() -> None:
    ep = synthetic_episode(6)
    records = CurationPipeline(labels=LabelConfig(chunk=3, text_actions=False)).curate(ep).records()
    for rec in records:
        assert rec.plan.actions is None and "action" not in rec.text
        assert len(rec.actions) == 3 and all(len(row) == 7 for row in rec.actions)
    forward = [r for r in records if r.kind == "forward"]
    np.testing.assert_allclose(forward[0].actions, np.round(ep.actions[:3], 4))


def _with_fault(episode: DemoEpisode, kind: str, step: int, **spec: int) -> DemoEpisode:
    from dataclasses import replace

    fault = {"kind": kind, "spec": {"kind": kind, **spec}, "object": "object 0", "step": step}
    return replace(episode, meta={**episode.meta, "fault": fault})


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 1000), st.integers(0, 40), st.integers(1, 30))
def test_no_forward_record_learns_the_actions_a_drop_forced(seed: int, step: int, duration: int) -> None:
    """A drop fault forced the gripper open (the recorded command is not the expert's): every
    forward record whose chunk holds one of those actions is left out, and only those."""
    plain = synthetic_episode(seed, n_goals=2)
    faulted = _with_fault(plain, "drop_object", step, duration=duration, delay=3)
    before = CurationPipeline().curate(plain).records()
    after = CurationPipeline().curate(faulted).records()
    forced = set(range(step, step + duration))
    touches = {
        r.frame
        for r in before
        if r.kind == "forward" and forced & set(range(r.frame, r.frame + r.action_valid))
    }
    assert [r for r in before if r.frame not in touches or r.kind == "rewind"] == after
    for r in after:
        if r.kind == "forward":
            assert not forced & set(range(r.frame, r.frame + r.action_valid))


@pytest.mark.parametrize("kind", ["knock_object", "push_arm", "block_arm"])
def test_faults_that_leave_the_commands_alone_keep_every_record(kind: str) -> None:
    plain = synthetic_episode(3, n_goals=2)
    faulted = _with_fault(plain, kind, 10, duration=20)
    assert CurationPipeline().curate(faulted).records() == CurationPipeline().curate(plain).records()
