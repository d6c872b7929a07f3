"""Place text labels next to their points so that no two labels overlap (pure geometry, no drawing).

A label goes at the first free spot among positions around its point, tried nearest first: right,
left, above, below and the diagonals, at growing distances; then anywhere in the image, nearest
first. A spot is free when it lies inside the image and meets no label placed before it and no box
to avoid (the markers).

Example:
    >>> place_labels([(50.0, 50.0), (52.0, 50.0)], [(8.0, 12.0), (8.0, 12.0)], (100.0, 100.0), gap=6.0)
    [(56.0, 44.0), (38.0, 44.0)]
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence

__all__ = ["Box", "overlaps", "place_labels"]

Box = tuple[float, float, float, float]
"""``(x0, y0, x1, y1)``: left, top, right, bottom in pixels."""

_RINGS = 6


def overlaps(a: Box, b: Box) -> bool:
    """Whether two boxes share any area (touching edges do not count)."""
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _around(x: float, y: float, w: float, h: float, gap: float) -> Iterator[tuple[float, float]]:
    """Top-left corners around the point ``(x, y)``, nearest first."""
    for k in range(1, _RINGS + 1):
        d = gap * k
        yield x + d, y - h / 2  # right
        yield x - d - w, y - h / 2  # left
        yield x - w / 2, y - d - h  # above
        yield x - w / 2, y + d  # below
        yield x + d, y - d - h  # above right
        yield x - d - w, y - d - h  # above left
        yield x + d, y + d  # below right
        yield x - d - w, y + d  # below left


def _anywhere(
    x: float, y: float, w: float, h: float, bounds: tuple[float, float]
) -> list[tuple[float, float]]:
    """Every grid corner inside ``bounds``, nearest to the point first."""
    cols = [i * w / 2 for i in range(int((bounds[0] - w) // (w / 2)) + 1)] if w > 0 else [0.0]
    rows = [j * h / 2 for j in range(int((bounds[1] - h) // (h / 2)) + 1)] if h > 0 else [0.0]
    spots = list(itertools.product(cols, rows))
    return sorted(spots, key=lambda p: ((p[0] + w / 2 - x) ** 2 + (p[1] + h / 2 - y) ** 2, p))


def place_labels(
    anchors: Sequence[tuple[float, float]],
    sizes: Sequence[tuple[float, float]],
    bounds: tuple[float, float],
    *,
    gap: float,
    avoid: Sequence[Box] = (),
) -> list[tuple[float, float]]:
    """Top-left corners for labels of ``sizes`` near ``anchors``, none overlapping another.

    Args:
        anchors: the point ``(x, y)`` of each label.
        sizes: the ``(width, height)`` of each label.
        bounds: ``(width, height)`` of the image; labels stay inside.
        gap: the distance from a point to its label's near edge (at least the marker's radius).
        avoid: boxes no label may cover (the markers).

    Returns:
        One corner per label, in order. When the image has no free spot left for a label (far
        more labels than fit), that label takes its first position around its point.
    """
    if len(anchors) != len(sizes):
        raise ValueError(f"one size per anchor: {len(anchors)} anchors, {len(sizes)} sizes")
    placed: list[Box] = []
    corners = []
    for (x, y), (w, h) in zip(anchors, sizes, strict=True):
        candidates = itertools.chain(_around(x, y, w, h, gap), _anywhere(x, y, w, h, bounds))
        first = None
        for cx, cy in candidates:
            box = (cx, cy, cx + w, cy + h)
            first = first or (cx, cy)
            inside = cx >= 0 and cy >= 0 and box[2] <= bounds[0] and box[3] <= bounds[1]
            if inside and not any(overlaps(box, other) for other in (*placed, *avoid)):
                break
        else:
            cx, cy = first if first is not None else (x, y)
        placed.append((cx, cy, cx + w, cy + h))
        corners.append((cx, cy))
    return corners
