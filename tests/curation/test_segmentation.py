"""Gripper segmentation: debouncing at the minimum duration, kinds, and the hold at the end."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spr_reference.curation import CurationError, DemoEpisode, GripperSegmenter, Segment
from spr_reference.curation.segmentation import check_segments, debounced_transitions


def _episode(grip: list[float]) -> DemoEpisode:
    return DemoEpisode("d", "go", np.c_[np.zeros((len(grip), 6)), grip])


def _runs(*pairs: tuple[int, int]) -> np.ndarray:
    return np.concatenate([np.full(n, bool(v)) for v, n in pairs])


@pytest.mark.parametrize(
    ("closed", "min_duration", "expected"),
    [
        (_runs((0, 5), (1, 5)), 5, [5]),  # the closed run lasts exactly min_duration: accepted
        (_runs((0, 5), (1, 4)), 5, []),  # one frame short at the end: chatter
        (_runs((0, 5), (1, 4), (0, 5)), 5, []),  # one frame short in the middle
        (_runs((0, 5), (1, 5), (0, 5)), 5, [5, 10]),
        (_runs((0, 6), (1, 2), (0, 1), (1, 6)), 3, [9]),  # chatter before the real close
        (_runs((1, 2), (0, 8), (1, 5)), 5, [10]),  # a short closed run at the start is chatter
        (_runs((0, 3)), 1, []),
        (_runs((0, 1), (1, 1), (0, 1)), 1, [1, 2]),
        (np.zeros(0, bool), 3, []),
    ],
)
def test_debounced_transitions_table(closed: np.ndarray, min_duration: int, expected: list[int]) -> None:
    assert debounced_transitions(closed, min_duration) == expected


def test_min_duration_must_be_positive() -> None:
    with pytest.raises(ValueError, match=re.escape("min_duration must be >= 1, actual value: 0")):
        GripperSegmenter(min_duration=0)


@pytest.mark.parametrize(
    ("grip", "hold_at_end", "expected"),
    [
        ([-1] * 4 + [1] * 6 + [-1] * 5, True, [(0, 4, "grasp"), (5, 10, "release")]),
        ([-1] * 4 + [1] * 6, True, [(0, 4, "grasp"), (5, 9, "hold")]),
        ([-1] * 4 + [1] * 6, False, [(0, 4, "grasp")]),
        ([-1] * 10, True, []),
        ([-1] * 4 + [1] * 2 + [-1] * 4, True, []),  # two closed frames < min_duration 3
    ],
)
def test_gripper_segmenter_table(
    grip: list[float], hold_at_end: bool, expected: list[tuple[int, int, str]]
) -> None:
    segments = GripperSegmenter(min_duration=3, hold_at_end=hold_at_end).segment(_episode(grip))
    assert [(s.start, s.end, s.kind) for s in segments] == expected


def test_threshold_reads_a_closedness_signal() -> None:
    ep = DemoEpisode("d", "go", np.zeros((8, 7)), gripper=np.array([0.0, 0, 0, 0.9, 0.9, 0.9, 0.2, 0.2]))
    segments = GripperSegmenter(threshold=0.5, min_duration=2).segment(ep)
    assert [(s.end, s.kind) for s in segments] == [(3, "grasp"), (6, "release")]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=80), st.integers(1, 6))
def test_transitions_alternate_and_last_long_enough(values: list[bool], min_duration: int) -> None:
    closed = np.array(values)
    frames = debounced_transitions(closed, min_duration)
    assert frames == sorted(set(frames))
    for a, b in itertools.pairwise(frames):
        assert closed[a] != closed[b]  # open/close alternate
    for f in frames:
        assert closed[f : f + min_duration].tolist() == [closed[f]] * min_duration


@pytest.mark.parametrize(
    ("segments", "message"),
    [
        ((Segment(0, 10),), "segment 0 must satisfy 0 <= start <= end < 10, actual: 0..10"),
        ((Segment(3, 2),), "segment 0 must satisfy 0 <= start <= end < 10, actual: 3..2"),
        ((Segment(0, 4), Segment(4, 6)), "segment 1 starts at 4, before the end of segment 0 (4)"),
    ],
)
def test_check_segments_errors(segments: tuple[Segment, ...], message: str) -> None:
    with pytest.raises(CurationError, match=re.escape(message)) as info:
        check_segments(segments, 10, "demo_7")
    assert info.value.demo == "demo_7"
