"""Track cleaning: outliers interpolated, the median filter never crosses a subtask boundary."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from spr_reference.curation import JumpOutlierFilter, SegmentMedianFilter, compose, discretise
from spr_reference.curation.smoothing import fill_missing, part_bounds


def _line(n: int = 30, speed: float = 3.0) -> np.ndarray:
    return np.c_[np.arange(n) * speed + 10, np.arange(n) * speed / 2 + 20]


@pytest.mark.parametrize("run", [1, 2, 3])
def test_outlier_runs_up_to_half_window_are_interpolated(run: int) -> None:
    track = _line()
    dirty = track.copy()
    dirty[10 : 10 + run] += [80.0, -60.0]
    clean, mask = JumpOutlierFilter(window=7).clean(dirty)
    assert mask.tolist() == [10 <= i < 10 + run for i in range(30)]
    np.testing.assert_allclose(clean, track, atol=1e-9)


@pytest.mark.parametrize("speed", [0.0, 1.0, 8.0, 30.0])
def test_straight_motion_at_any_speed_is_untouched(speed: float) -> None:
    track = _line(speed=speed)
    clean, mask = JumpOutlierFilter().clean(track)
    assert not mask.any()
    np.testing.assert_array_equal(clean, track)


def test_small_jitter_below_min_jump_stays() -> None:
    track = _line()
    track[5] += [3.0, 0.0]  # under min_jump=4
    assert not JumpOutlierFilter().clean(track)[1].any()


def test_spikes_at_the_ends_are_found() -> None:
    track = _line()
    track[0] += 90
    track[-1] -= 90
    clean, mask = JumpOutlierFilter().clean(track)
    assert mask[0] and mask[-1] and mask.sum() == 2
    np.testing.assert_allclose(clean[[0, -1]], _line()[[1, -2]])  # held from the nearest good frame


def test_missing_frames_are_filled() -> None:
    track = _line(6)
    track[[0, 2, 5]] = np.nan
    np.testing.assert_allclose(
        fill_missing(track), [track[1], track[1], (track[1] + track[3]) / 2, track[3], track[4], track[4]]
    )
    with pytest.raises(ValueError, match="the gripper track has no valid frame"):
        fill_missing(np.full((3, 2), np.nan))


def test_part_bounds() -> None:
    lo, hi = part_bounds(np.array([0, 0, 1, 1, 1, 3]))
    assert lo.tolist() == [0, 0, 2, 2, 2, 5]
    assert hi.tolist() == [1, 1, 4, 4, 4, 5]


@pytest.mark.parametrize("window", [0, 2, -1])
def test_median_window_must_be_odd_positive(window: int) -> None:
    with pytest.raises(ValueError, match=f"window must be odd and >= 1, actual value: {window}"):
        SegmentMedianFilter(window)


@st.composite
def _tracks_with_parts(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    n = draw(st.integers(1, 40))
    track = draw(arrays(np.float64, (n, 2), elements=st.floats(-50, 300, allow_nan=False)))
    cuts = sorted(draw(st.sets(st.integers(1, max(1, n - 1)), max_size=5)))
    parts = np.searchsorted(np.array(cuts), np.arange(n), side="right")
    return track, parts


@settings(max_examples=80, deadline=None)
@given(_tracks_with_parts(), st.sampled_from([1, 3, 5, 7]))
def test_median_filter_never_mixes_parts(data: tuple[np.ndarray, np.ndarray], window: int) -> None:
    track, parts = data
    out = SegmentMedianFilter(window).smooth(track, parts)
    for part in np.unique(parts):
        inside = parts == part
        # Each part's output depends only on its own frames.
        alone = SegmentMedianFilter(window).smooth(track[inside], np.zeros(inside.sum(), int))
        np.testing.assert_array_equal(out[inside], alone)
        lo, hi = track[inside].min(axis=0), track[inside].max(axis=0)
        assert (out[inside] >= lo).all() and (out[inside] <= hi).all()


@settings(max_examples=60, deadline=None)
@given(
    arrays(
        np.float64, st.tuples(st.integers(0, 30), st.just(2)), elements=st.floats(-1e3, 1e3, allow_nan=False)
    )
)
def test_discretise_is_on_the_grid(track: np.ndarray) -> None:
    points = discretise(track)
    assert points.dtype == np.int64
    assert ((points >= 0) & (points <= 255)).all()


def test_composed_default_chain() -> None:
    track = _line()
    track[12] += 100
    parts = (np.arange(30) > 15).astype(int)
    out = compose([JumpOutlierFilter(), SegmentMedianFilter(3)]).smooth(track, parts)
    np.testing.assert_allclose(out, _line(), atol=1e-9)
