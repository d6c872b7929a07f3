"""Small geometric helpers for the expert: object extents, grasp axes, rotation errors."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "Extents",
    "geom_corners",
    "narrowest_axis",
    "rot_z",
    "rotation_error",
]

_CORNER_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


def geom_corners(sim: Any, geom_ids: Sequence[int]) -> NDArray[np.float64]:
    """World coordinates of the bounding-box corners of MuJoCo geoms, shape ``(8 * n, 3)``."""
    model, data = sim.model, sim.data
    out = []
    for gid in geom_ids:
        aabb = np.asarray(model.geom_aabb[gid], dtype=float)
        local = aabb[:3] + _CORNER_SIGNS * aabb[3:]
        rot = np.asarray(data.geom_xmat[gid], dtype=float).reshape(3, 3)
        out.append(local @ rot.T + np.asarray(data.geom_xpos[gid], dtype=float))
    return np.concatenate(out) if out else np.zeros((0, 3))


@dataclass(frozen=True, slots=True)
class Extents:
    """World-axis bounding box of an object: ``low``/``high`` corners (3,)."""

    low: NDArray[np.float64]
    high: NDArray[np.float64]
    corners: NDArray[np.float64]

    @property
    def center(self) -> NDArray[np.float64]:
        """Centre of the box."""
        return 0.5 * (self.low + self.high)

    @property
    def height(self) -> float:
        """Vertical size in metres."""
        return float(self.high[2] - self.low[2])

    @classmethod
    def of(cls, corners: NDArray[np.float64]) -> Extents:
        """Box around a set of corner points."""
        return cls(corners.min(axis=0), corners.max(axis=0), corners)


def narrowest_axis(
    corners: NDArray[np.float64], prefer: NDArray[np.float64], tolerance: float = 0.006
) -> tuple[NDArray[np.float64], float]:
    """The horizontal direction across which the points are narrowest, and that width.

    Directions whose width is within ``tolerance`` of the narrowest are treated as equal, and the
    one closest to ``prefer`` (a horizontal unit vector; sign ignored) wins, so round objects need
    no rotation.
    """
    angles = np.radians(np.arange(0, 180, 3))
    dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    proj = corners[:, :2] @ dirs.T
    widths = proj.max(axis=0) - proj.min(axis=0)
    ok = widths <= widths.min() + tolerance
    closeness = np.abs(dirs @ prefer[:2])
    best = int(np.argmax(np.where(ok, closeness, -1.0)))
    return np.array([dirs[best, 0], dirs[best, 1], 0.0]), float(widths[best])


def rot_z(angle: float) -> NDArray[np.float64]:
    """Rotation matrix about the world z axis."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_error(target: NDArray[np.float64], current: NDArray[np.float64]) -> NDArray[np.float64]:
    """World-frame axis-angle vector rotating ``current`` onto ``target`` (both 3x3)."""
    return np.asarray(Rotation.from_matrix(target @ current.T).as_rotvec(), dtype=np.float64)


def wrap_half_turn(angle: float) -> float:
    """Wrap an angle to ``(-pi/2, pi/2]`` (a parallel gripper is symmetric under half turns)."""
    return (angle + math.pi / 2) % math.pi - math.pi / 2
