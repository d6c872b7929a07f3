"""Per-frame labels: a worked table, agreement with the per-frame reference, and invariants."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor._plan import Point
from spr_reference.curation import LabelConfig, compute_labels
from spr_reference.curation.labels import sample_frames
from spr_reference.curation.labels_reference import reference_frame_labels, reference_plans


def _points(n: int) -> np.ndarray:
    return np.c_[np.arange(n) * 10 % 256, np.arange(n) * 3 % 256]


def test_worked_example() -> None:
    points, actions = _points(12), np.tile(np.arange(7.0) / 10, (12, 1))
    labels = compute_labels(
        points, [4, 9], ["pick up the a", "place it on the b"], actions, LabelConfig(chunk=4)
    )
    assert labels.count.tolist() == [2] * 5 + [1] * 5 + [0] * 2  # a subtask counts at its completion frame
    assert labels.subtask_points.tolist() == [[40, 12], [90, 27]]
    plans = labels.plans()
    assert plans[0].trajectory == tuple(Point(*points[f]) for f in (0, 1, 2, 3, 4))
    assert plans[4].trajectory == (Point(40, 12),)
    assert plans[5].trajectory == tuple(Point(*points[f]) for f in (5, 6, 7, 8, 9))
    assert plans[8].trajectory == (Point(80, 24), Point(90, 27))
    assert plans[10].trajectory == (Point(100, 30), Point(110, 33))  # no subtask left: to the last frame
    assert [s.description for s in plans[5].subtasks] == ["place it on the b"]
    assert plans[10].count == 0 and plans[10].subtasks == ()


@pytest.mark.parametrize(
    ("t", "target", "expected"),
    [
        (0, 0, [0]),
        (0, 1, [0, 1]),
        (0, 3, [0, 1, 2, 3]),
        (0, 4, [0, 1, 2, 3, 4]),  # exactly 5 frames
        (0, 5, [0, 1, 3, 4, 5]),  # one over: 1.25 -> 1, 2.5 -> 3 (half up), 3.75 -> 4
        (3, 43, [3, 13, 23, 33, 43]),
    ],
)
def test_sample_frames_table(t: int, target: int, expected: list[int]) -> None:
    frames, m = sample_frames(np.array([t]), np.array([target]), 5)
    assert frames[0, : m[0]].tolist() == expected


@pytest.mark.parametrize(
    ("pad", "last_rows"),
    [
        ("hold", [[0.6, 0.6, 0.6, 0.6, 0.6, 0.6, 1.0], [0, 0, 0, 0, 0, 0, 1.0], [0, 0, 0, 0, 0, 0, 1.0]]),
        ("repeat", [[0.6, 0.6, 0.6, 0.6, 0.6, 0.6, 1.0]] * 3),
    ],
)
def test_chunk_padding(pad: str, last_rows: list[list[float]]) -> None:
    actions = np.c_[np.repeat((np.arange(7) / 10)[:, None], 6, axis=1), np.ones(7)]
    labels = compute_labels(_points(7), [6], [None], actions, LabelConfig(chunk=3, pad=pad))  # type: ignore[arg-type]
    assert labels.action_valid.tolist() == [3, 3, 3, 3, 3, 2, 1]
    np.testing.assert_allclose(labels.actions[-1], last_rows)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"chunk": 0}, "chunk must be >= 1, actual value: 0"),
        ({"max_points": 0}, "max_points must be in [1, 32], actual value: 0"),
        ({"pad": "zero"}, "pad must be 'hold' or 'repeat', actual value: 'zero'"),
        ({"variant": "x"}, "variant must be one of ['full', 'no-semantics', 'baseline'], actual value: 'x'"),
    ],
)
def test_config_errors(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        LabelConfig(**kwargs)  # type: ignore[arg-type]


@st.composite
def _demo(draw: st.DrawFn) -> tuple[np.ndarray, list[int], np.ndarray, LabelConfig]:
    n = draw(st.integers(1, 60))
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    points = rng.integers(0, 256, size=(n, 2))
    ends = sorted(draw(st.sets(st.integers(0, n - 1), max_size=5)))
    actions = rng.uniform(-1, 1, size=(n, 7))
    config = LabelConfig(
        chunk=draw(st.integers(1, 10)),
        max_points=draw(st.integers(1, 6)),
        pad=draw(st.sampled_from(["hold", "repeat"])),
        variant=draw(st.sampled_from(["full", "no-semantics", "baseline"])),
    )
    return points, ends, actions, config


@settings(max_examples=80, deadline=None)
@given(_demo())
def test_vectorised_equals_per_frame_reference(
    demo: tuple[np.ndarray, list[int], np.ndarray, LabelConfig],
) -> None:
    points, ends, actions, config = demo
    descriptions = [f"step {i}" for i in range(len(ends))]
    traj_ends = ends[-1:] if config.variant == "baseline" else ends
    labels = compute_labels(points, ends, descriptions, actions, config, trajectory_ends=traj_ends)
    assert labels.plans() == reference_plans(points, ends, descriptions, actions, config, traj_ends)
    for t in range(len(points)):
        assert (
            labels.action_valid[t] == reference_frame_labels(points, ends, actions, config, t, traj_ends)[4]
        )


@settings(max_examples=80, deadline=None)
@given(_demo())
def test_invariants(demo: tuple[np.ndarray, list[int], np.ndarray, LabelConfig]) -> None:
    points, ends, actions, config = demo
    labels = compute_labels(points, ends, [None] * len(ends), actions, config)
    assert (np.diff(labels.count) <= 0).all()  # never increases along a forward demo
    assert labels.count[0] == len(ends)
    assert ((labels.trajectory_length >= 1) & (labels.trajectory_length <= config.max_points)).all()
    assert ((labels.trajectory >= 0) & (labels.trajectory <= 255)).all()
    for t, plan in enumerate(labels.plans()):
        assert plan.trajectory is not None and plan.trajectory[0] == Point(
            *points[t]
        )  # starts at the gripper
        if config.variant != "baseline":
            assert plan.subtasks is not None and len(plan.subtasks) == plan.count
