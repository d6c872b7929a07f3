"""Re-grasps: failed attempts folded into the subtask they retry, and the count regressions they label."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import parse_plan
from spr_reference.curation import CurationError, CurationPipeline, DemoEpisode, GoalSpec, TaskStructure
from spr_reference.curation.regrasp import RegraspSegmenter, attempt_ends, labels_with_retries
from spr_reference.curation.segmentation import GripperSegmenter, Retry, Segment, check_segments

ON = GoalSpec("on", "bowl", "plate")
LIFT = GoalSpec("lift", "cube")
OPEN, HELD, EMPTY = 0.08, 0.006, 0.0008


def _episode(
    runs: list[tuple[int, int, float]], goals: tuple[GoalSpec, ...] = (ON,), width: bool = True
) -> DemoEpisode:
    """Runs of ``(command, frames, finger gap)``."""
    grip = np.concatenate([np.full(n, float(c)) for c, n, _ in runs])
    gap = np.concatenate([np.full(n, g) for _, n, g in runs])
    n = len(grip)
    return DemoEpisode(
        "demo_0",
        "put the bowl on the plate",
        np.c_[np.zeros((n, 6)), grip],
        grip_pixels=np.c_[np.linspace(10, 240, n), np.linspace(200, 30, n)],
        task=TaskStructure(goals),
        gripper_width=gap if width else None,
    )


def _shape(segments: tuple[Segment, ...]) -> list[tuple[str, int, int, tuple[tuple[int, int], ...]]]:
    return [(s.kind, s.start, s.end, tuple((r.end, r.regress) for r in s.retries)) for s in segments]


@pytest.mark.parametrize(
    ("runs", "goals", "width", "expected"),
    [
        # grasp, place: nothing to fold
        (
            [(-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN)],
            (ON,),
            True,
            [("grasp", 0, 10, ()), ("release", 11, 20, ())],
        ),
        # dropped after a grasp (held until the open): the object is lost when the gripper opens
        (
            [(-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN)],
            (ON,),
            True,
            [("grasp", 0, 30, ((10, 20),)), ("release", 31, 40, ())],
        ),
        # without the finger gap: the same
        (
            [(-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN)],
            (ON,),
            False,
            [("grasp", 0, 30, ((10, 20),)), ("release", 31, 40, ())],
        ),
        # closed on nothing: never held, the subtask never counted as done
        (
            [(-1, 10, OPEN), (1, 10, EMPTY), (-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN)],
            (ON,),
            True,
            [("grasp", 0, 30, ((10, 11),)), ("release", 31, 40, ())],
        ),
        # held for a while, then slipped out (the gap closes) before the open
        (
            [(-1, 10, OPEN), (1, 30, HELD), (1, 10, EMPTY), (-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN)],
            (ON,),
            True,
            [("grasp", 0, 60, ((10, 40),)), ("release", 61, 70, ())],
        ),
        # two failed attempts
        (
            [
                (-1, 5, OPEN),
                (1, 5, HELD),
                (-1, 5, OPEN),
                (1, 5, HELD),
                (-1, 5, OPEN),
                (1, 5, HELD),
                (-1, 5, OPEN),
            ],
            (ON,),
            True,
            [("grasp", 0, 25, ((5, 10), (15, 20))), ("release", 26, 30, ())],
        ),
        # a lift: the failed attempt before the final hold
        (
            [(-1, 10, OPEN), (1, 10, EMPTY), (-1, 10, OPEN), (1, 10, HELD)],
            (LIFT,),
            True,
            [("grasp", 0, 30, ((10, 11),)), ("hold", 31, 39, ())],
        ),
        # two goals: the attempt that emptied is the failed one
        (
            [
                (-1, 5, OPEN),
                (1, 5, HELD),
                (-1, 5, OPEN),
                (1, 5, EMPTY),
                (-1, 5, OPEN),
                (1, 5, HELD),
                (-1, 5, OPEN),
            ],
            (ON, GoalSpec("on", "cup", "plate")),
            True,
            [
                ("grasp", 0, 5, ()),
                ("release", 6, 10, ()),
                ("grasp", 11, 25, ((15, 16),)),
                ("release", 26, 30, ()),
            ],
        ),
        # two goals, no evidence of which attempt failed: left as it is (the describer refuses it)
        (
            [
                (-1, 5, OPEN),
                (1, 5, HELD),
                (-1, 5, OPEN),
                (1, 5, HELD),
                (-1, 5, OPEN),
                (1, 5, HELD),
                (-1, 5, OPEN),
            ],
            (ON, GoalSpec("on", "cup", "plate")),
            True,
            [
                ("grasp", 0, 5, ()),
                ("release", 6, 10, ()),
                ("grasp", 11, 15, ()),
                ("release", 16, 20, ()),
                ("grasp", 21, 25, ()),
                ("release", 26, 30, ()),
            ],
        ),
        # the place completes while still held (a final hold): the failed attempt folds the same
        (
            [(-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN), (1, 10, HELD)],
            (ON,),
            True,
            [("grasp", 0, 30, ((10, 20),)), ("hold", 31, 39, ())],
        ),
    ],
)
def test_regrasp_segmenter_table(runs: list, goals: tuple, width: bool, expected: list) -> None:
    ep = _episode(runs, goals, width)
    segments = RegraspSegmenter(GripperSegmenter(min_duration=3)).segment(ep)
    assert _shape(segments) == expected
    check_segments(segments, ep.length)


def test_an_odd_extra_segment_is_not_an_attempt() -> None:
    ep = _episode([(-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN), (1, 10, HELD)])
    segments = RegraspSegmenter(GripperSegmenter(min_duration=3, hold_at_end=False)).segment(ep)
    assert _shape(segments) == [("grasp", 0, 10, ()), ("release", 11, 20, ()), ("grasp", 21, 30, ())]


def test_without_a_task_structure_nothing_is_folded() -> None:
    ep = _episode([(-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN)])
    ep = DemoEpisode(ep.demo_id, ep.instruction, ep.actions, grip_pixels=ep.grip_pixels)
    assert len(RegraspSegmenter().segment(ep)) == 4


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"empty_width": 0.0}, "empty_width must be > 0, actual value: 0.0"),
        ({"settle": -1}, "settle must be >= 0, actual value: -1"),
    ],
)
def test_regrasp_settings_are_checked(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        RegraspSegmenter(**kwargs)


@pytest.mark.parametrize(
    ("retries", "message"),
    [
        (
            (Retry(5, 5),),
            "retry 0 of segment 0 must satisfy -1 < end < regress <= 20, actual: end 5, regress 5",
        ),
        (
            (Retry(5, 21),),
            "retry 0 of segment 0 must satisfy -1 < end < regress <= 20, actual: end 5, regress 21",
        ),
        (
            (Retry(5, 10), Retry(8, 12)),
            "retry 1 of segment 0 must satisfy 9 < end < regress <= 20, actual: end 8, regress 12",
        ),
    ],
)
def test_check_segments_rejects_bad_retries(retries: tuple, message: str) -> None:
    with pytest.raises(CurationError, match=re.escape(message)):
        check_segments((Segment(0, 20, retries=retries),), 30, "d")


def test_a_failed_grasp_labels_a_count_regression() -> None:
    runs = [(-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN), (1, 10, HELD), (-1, 10, OPEN)]
    curated = CurationPipeline().curate(_episode(runs))
    forward = [r for r in curated.records() if r.kind == "forward"]
    counts = [r.plan.count for r in forward]
    # 2 up to the failed close (10), 1 while it holds, 2 again from the drop (20) to the re-grasp (30)
    assert counts == [2] * 11 + [1] * 9 + [2] * 11 + [1] * 10 + [0] * 9
    point = curated.points
    assert forward[0].plan.subtasks[0].point == (point[10][0], point[10][1])  # aims at the attempt
    assert forward[20].plan.subtasks[0].point == (point[30][0], point[30][1])  # then at the re-grasp
    assert forward[15].plan.subtasks[0].description == "place it on the plate"
    for rec in curated.records():
        assert parse_plan(rec.text) == rec.plan
    rewind = [r for r in curated.records() if r.kind == "rewind"]
    assert [r.frame for r in rewind] == list(range(10, -1, -1))  # back from the first attempt


def test_labels_with_retries_equal_plain_labels_without_retries() -> None:
    from spr_reference.curation.labels import LabelConfig, compute_labels

    points = np.c_[np.arange(30), np.arange(30)[::-1]].astype(np.int64)
    segments = (Segment(0, 9, "a"), Segment(10, 19, "b"))
    actions = np.zeros((30, 7))
    a = labels_with_retries(points, segments, actions, LabelConfig())
    b = compute_labels(points, [9, 19], ("a", "b"), actions, LabelConfig())
    assert a.plans() == b.plans()


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.integers(3, 12), st.integers(3, 12), st.booleans()), min_size=0, max_size=3),
    st.integers(3, 12),
)
def test_count_rises_only_where_an_attempt_lost_the_object(attempts: list, tail: int) -> None:
    runs: list[tuple[int, int, float]] = [(-1, 6, OPEN)]
    for closed, opened, empty in attempts:  # failed attempts
        runs += [(1, closed, EMPTY if empty else HELD), (-1, opened, OPEN)]
    runs += [(1, 8, HELD), (-1, tail, OPEN)]
    ep = _episode(runs)
    curated = CurationPipeline(segmenter=RegraspSegmenter(GripperSegmenter(min_duration=3))).curate(ep)
    (grasp, _) = curated.segments
    assert len(grasp.retries) == len(attempts)
    regress = {r.regress for r in grasp.retries}
    forward = [r for r in curated.records() if r.kind == "forward"]
    for before, after in itertools.pairwise(forward):
        assert after.plan.count <= before.plan.count or after.frame in regress
        assert after.plan.count == len(after.plan.subtasks)
    for rec in curated.records():
        assert parse_plan(rec.text) == rec.plan
    epochs = attempt_ends(curated.segments)
    assert [t for t, _ in epochs] == sorted({0, *regress})
