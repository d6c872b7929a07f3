"""What the scripted expert says: its 3D plan written as the perfect SPR answer.

The expert (:mod:`~spr_reference.expert.scripted`) knows its plan in the world: the subtasks left,
each a description and the 3D point where the grip site ends it (``pick up the <object>``,
``place it in|on the <target>``, ``lift it up``), and the 3D path of the hand to the next one.
:func:`spr_answer` writes that plan in the SPR answer's terms: points projected onto the
256-grid of the policy image, the path sampled at evenly spaced points, the action chunk.

Example:
    >>> describe("basket_1_contain_region"), describe("cubeA")
    ('basket', 'red cube')
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from typing import Final

import numpy as np
from numpy.typing import NDArray

from progress_monitor import Plan, Point, Subtask

__all__ = ["describe", "spr_answer"]

GridPoint = Callable[[NDArray[np.float64]], Point]
"""Projects a world point onto the policy image's 256-grid."""

_TABLE_PREFIX = re.compile(
    r"^(?:main_table|kitchen_table|living_room_table|study_table|coffee_table|floor|table)_"
)
_ROBOSUITE_NAMES: Final = {"cube": "red cube", "cubeA": "red cube", "cubeB": "green cube"}


def describe(name: str) -> str:
    """A short human name for a LIBERO object or region (``"basket_1_contain_region"`` -> ``"basket"``)."""
    if name in _ROBOSUITE_NAMES:
        return _ROBOSUITE_NAMES[name]
    text = _TABLE_PREFIX.sub("", name)
    text = re.sub(r"_(?:contain_)?region$", "", text)
    text = re.sub(r"_\d+", "", text)
    return " ".join(text.replace("_", " ").split()) or name


def spr_answer(
    subtasks: Sequence[tuple[str, NDArray[np.float64]]],
    path: Sequence[NDArray[np.float64]],
    actions: NDArray[np.float64],
    *,
    grid: GridPoint,
    points: int,
) -> Plan:
    """The SPR answer of a plan: ``subtasks`` (description, world point where it ends), the hand's
    ``path`` from its current position (world points), and the action chunk.

    The trajectory samples the path at ``points`` evenly spaced arc lengths, projected by ``grid``,
    with consecutive repeats dropped (a path shorter than 1 µm, or ``points == 1``: its start).
    """
    return Plan(
        count=len(subtasks),
        subtasks=tuple(Subtask(text, grid(point)) for text, point in subtasks),
        trajectory=_trajectory(path, grid, points),
        actions=tuple(tuple(float(v) for v in row) for row in actions),
    )


def _trajectory(path: Sequence[NDArray[np.float64]], grid: GridPoint, n: int) -> tuple[Point, ...]:
    pts = np.stack(path)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    total = float(seg.sum())
    if total < 1e-6 or n == 1:
        samples = pts[:1]
    else:
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        at = np.linspace(0.0, total, n)
        samples = np.stack([np.interp(at, cum, pts[:, k]) for k in range(3)], axis=1)
    out: list[Point] = []
    for p in samples:
        q = grid(p)
        if not out or out[-1] != q:
            out.append(q)
    return tuple(out)
