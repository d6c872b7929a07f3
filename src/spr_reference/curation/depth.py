"""Depth perception codes: a metric depth map -> a coarse grid of ``<DEPTH_k>`` codes, ``k`` in 0..127.

MolmoAct writes about 100 depth tokens (a 10 x 10 grid) before its plan; its codes come from a
learned VQ-VAE. Ours are a transparent, invertible stand-in built from the simulator's metric depth:

1. the ``(H, W)`` depth map (metres along the camera's viewing axis, the policy image's orientation)
   is split into a ``G x G`` grid of cells: cell ``(i, j)`` holds rows
   ``floor(i * H / G) .. floor((i + 1) * H / G) - 1`` and the matching columns;
2. each cell's *median* depth is quantised linearly between ``near`` and ``far``
   (default :data:`DEPTH_NEAR` = 0.3 m, :data:`DEPTH_FAR` = 2.5 m)::

       code = min(127, floor((clip(d, near, far) - near) / (far - near) * 128))

   so code ``k`` covers ``[near + k * w, near + (k + 1) * w)`` with ``w = (far - near) / 128``
   (1.7 cm by default); nearer than ``near`` gives 0, ``far`` and beyond give 127;
3. the codes are listed row-major (``i * G + j``): ``G * G`` codes per frame.

The inverse, :func:`depth_from_codes`, gives the bin centre ``near + (k + 0.5) * w``: within half a
bin of any depth in ``[near, far]``.

Example:
    >>> quantise_depth(np.array([0.0, 0.3, 1.41, 2.5, 9.0])).tolist()
    [0, 0, 64, 127, 127]
    >>> round(float(depth_from_codes(np.array([64]))[0]), 4)
    1.4086
    >>> DepthCodes(grid=2).codes(np.array([[[0.5, 0.5], [2.0, 3.0]]])).tolist()
    [[11, 11, 98, 127]]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "DEPTH_FAR",
    "DEPTH_LEVELS",
    "DEPTH_NEAR",
    "DepthCodes",
    "cell_medians",
    "depth_from_codes",
    "quantise_depth",
]

DEPTH_LEVELS: Final = 128
"""Number of depth codes (``<DEPTH_0>`` .. ``<DEPTH_127>``)."""
DEPTH_NEAR: Final = 0.3
"""Default near end of the quantised range, metres (code 0)."""
DEPTH_FAR: Final = 2.5
"""Default far end of the quantised range, metres (code 127 and beyond)."""


def _check_range(near: float, far: float) -> None:
    if not (np.isfinite(near) and np.isfinite(far) and 0.0 <= near < far):
        raise ValueError(f"the depth range must satisfy 0 <= near < far, actual value: ({near}, {far})")


def quantise_depth(
    metres: NDArray[np.floating[Any]] | float, near: float = DEPTH_NEAR, far: float = DEPTH_FAR
) -> NDArray[np.int64]:
    """Depth codes ``0..127`` of metric depths (any shape), linear between ``near`` and ``far``, clipped.

    Raises:
        ValueError: the range is not ``0 <= near < far``, or a depth is NaN.
    """
    _check_range(near, far)
    d = np.asarray(metres, dtype=np.float64)
    if np.isnan(d).any():
        raise ValueError("depth must not be NaN")
    scaled = (np.clip(d, near, far) - near) / (far - near) * DEPTH_LEVELS
    return np.minimum(np.floor(scaled), DEPTH_LEVELS - 1).astype(np.int64)


def depth_from_codes(
    codes: NDArray[np.integer[Any]] | int, near: float = DEPTH_NEAR, far: float = DEPTH_FAR
) -> NDArray[np.float64]:
    """The bin centres (metres) of depth codes: the inverse of :func:`quantise_depth`.

    Raises:
        ValueError: a code is outside ``0..127``, or the range is not ``0 <= near < far``.
    """
    _check_range(near, far)
    k = np.asarray(codes)
    if k.size and (k.min() < 0 or k.max() >= DEPTH_LEVELS):
        raise ValueError(
            f"depth codes must be in [0, {DEPTH_LEVELS - 1}], actual range: [{k.min()}, {k.max()}]"
        )
    return np.asarray(near + (k.astype(np.float64) + 0.5) * (far - near) / DEPTH_LEVELS, dtype=np.float64)


def cell_medians(depth: NDArray[np.floating[Any]], grid: int) -> NDArray[np.float64]:
    """Median depth of each cell of a ``grid x grid`` split of ``(T, H, W)`` maps: ``(T, grid * grid)``.

    Cells are row-major; cell ``(i, j)`` spans rows ``floor(i * H / grid)`` to
    ``floor((i + 1) * H / grid) - 1`` (columns alike).

    Raises:
        ValueError: ``depth`` is not ``(T, H, W)``, or a side is shorter than ``grid``.
    """
    maps = np.asarray(depth, dtype=np.float64)
    if maps.ndim != 3:
        raise ValueError(f"depth maps must have shape (T, H, W), actual shape: {maps.shape}")
    if grid < 1:
        raise ValueError(f"the depth grid must be >= 1, actual value: {grid}")
    _, height, width = maps.shape
    if height < grid or width < grid:
        raise ValueError(
            f"a {grid} x {grid} depth grid needs maps of at least {grid} px, actual: {height} x {width}"
        )
    rows = [height * i // grid for i in range(grid + 1)]
    cols = [width * j // grid for j in range(grid + 1)]
    out = np.empty((maps.shape[0], grid * grid), dtype=np.float64)
    for i in range(grid):
        for j in range(grid):
            cell = maps[:, rows[i] : rows[i + 1], cols[j] : cols[j + 1]]
            out[:, i * grid + j] = np.median(cell.reshape(len(cell), -1), axis=1)
    return out


@dataclass(frozen=True, slots=True)
class DepthCodes:
    """How metric depth maps become depth codes (see the module docstring).

    Args:
        grid: cells per side ``G``; each frame gets ``G * G`` codes (``G * G <= 256``).
        near: depth of code 0, metres.
        far: depth of code 127, metres.

    Example:
        >>> DepthCodes().grid, DepthCodes().tokens
        (10, 100)
    """

    grid: int = 10
    near: float = DEPTH_NEAR
    far: float = DEPTH_FAR

    def __post_init__(self) -> None:
        if not 1 <= self.grid <= 16:
            raise ValueError(
                f"the depth grid must be in [1, 16] (at most 256 codes), actual value: {self.grid}"
            )
        _check_range(self.near, self.far)

    @property
    def tokens(self) -> int:
        """Depth codes per frame, ``grid * grid`` (the model's ``AnswerSpec.depth_tokens``)."""
        return self.grid * self.grid

    def codes(self, depth: NDArray[np.floating[Any]]) -> NDArray[np.int64]:
        """Codes ``(T, grid * grid)`` of ``(T, H, W)`` metric depth maps."""
        return quantise_depth(cell_medians(depth, self.grid), self.near, self.far)
