"""Label layout: labels sit next to their points, inside the image, never over another label."""

from __future__ import annotations

import itertools
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spr_reference.viz.layout import overlaps, place_labels

W, H = 10.0, 14.0


@pytest.mark.parametrize(
    ("anchors", "expected"),
    [
        ([(50.0, 50.0)], [(56.0, 43.0)]),  # alone: to the right, centred on the point
        ([(98.0, 50.0)], [(82.0, 43.0)]),  # at the right edge: to the left
        ([(50.0, 2.0)], [(45.0, 8.0)]),  # at the top edge, right and left fit nowhere: below
        ([(50.0, 50.0), (52.0, 50.0)], [(56.0, 43.0), (36.0, 43.0)]),  # 2 px apart: right, then left
        ([(50.0, 50.0), (50.0, 50.0), (50.0, 50.0)], [(56.0, 43.0), (34.0, 43.0), (45.0, 30.0)]),
    ],
)
def test_labels_take_the_nearest_free_spot(anchors, expected):
    assert place_labels(anchors, [(W, H)] * len(anchors), (100.0, 100.0), gap=6.0) == expected


def test_a_label_never_covers_a_box_to_avoid():
    ring = (54.0, 40.0, 70.0, 60.0)  # another marker just right of the point
    ((x, y),) = place_labels([(50.0, 50.0)], [(W, H)], (100.0, 100.0), gap=6.0, avoid=[ring])
    assert not overlaps((x, y, x + W, y + H), ring)


def test_sizes_must_match_anchors():
    with pytest.raises(ValueError, match=re.escape("one size per anchor: 2 anchors, 1 sizes")):
        place_labels([(1.0, 1.0), (2.0, 2.0)], [(W, H)], (100.0, 100.0), gap=3.0)


@pytest.mark.parametrize(
    ("a", "b", "expected"),
    [
        ((0, 0, 10, 10), (5, 5, 15, 15), True),
        ((0, 0, 10, 10), (10, 0, 20, 10), False),  # touching edges
        ((0, 0, 10, 10), (0, 10, 10, 20), False),
        ((0, 0, 10, 10), (2, 2, 3, 3), True),  # inside
    ],
)
def test_overlaps(a, b, expected):
    assert overlaps(a, b) is expected and overlaps(b, a) is expected


points = st.tuples(st.floats(0, 384), st.floats(0, 384))


@settings(max_examples=100)
@given(
    anchors=st.lists(points, min_size=1, max_size=8),
    w=st.floats(4, 24),
    h=st.floats(8, 20),
    gap=st.floats(3, 10),
)
def test_labels_never_overlap_and_stay_inside(anchors, w, h, gap):
    rings = [(x - gap + 2, y - gap + 2, x + gap - 2, y + gap - 2) for x, y in anchors]
    corners = place_labels(anchors, [(w, h)] * len(anchors), (384.0, 384.0), gap=gap, avoid=rings)
    boxes = [(x, y, x + w, y + h) for x, y in corners]
    assert all(min(b[0], b[1]) >= 0 and max(b[2], b[3]) <= 384 for b in boxes)
    assert not any(overlaps(a, b) for a, b in itertools.combinations(boxes, 2))
    assert not any(overlaps(b, r) for b in boxes for r in rings)
