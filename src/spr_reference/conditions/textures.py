"""Procedural textures for the texture-swap perturbation (:class:`.perturbations.SurfaceTexture`).

The env writes them into its model (:meth:`~spr_reference.sim.perturbable.PerturbationTarget.write_texture`)
and restores the originals at the next reset.

Example:
    >>> image = procedural_texture("checker", 64, 64, colours, 8, rng)  # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any, Final, Literal

import numpy as np
from numpy.typing import NDArray

__all__ = ["PATTERNS", "Pattern", "procedural_texture"]

Pattern = Literal["checker", "stripes", "noise"]
PATTERNS: Final[tuple[Pattern, ...]] = ("checker", "stripes", "noise")


def procedural_texture(
    kind: Pattern,
    height: int,
    width: int,
    colours: NDArray[np.floating[Any]],
    cells: int,
    rng: np.random.Generator,
) -> NDArray[np.uint8]:
    """A ``(height, width, 3)`` uint8 texture: two ``colours`` (rows of RGB in ``[0, 1]``) in a
    checkerboard, stripes at a seeded angle, or blotchy noise, about ``cells`` cells across."""
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float64)
    cell = max(width, 1) / max(cells, 1)
    if kind == "checker":
        weight = ((rows // cell + cols // cell) % 2).astype(np.float64)
    elif kind == "stripes":
        angle = rng.uniform(0.0, np.pi)
        weight = (((rows * np.cos(angle) + cols * np.sin(angle)) // cell) % 2).astype(np.float64)
    else:
        coarse = rng.uniform(0.0, 1.0, size=(cells + 1, cells + 1))
        r = rows / max(height - 1, 1) * cells
        c = cols / max(width - 1, 1) * cells
        r0, c0 = np.minimum(r.astype(int), cells - 1), np.minimum(c.astype(int), cells - 1)
        fr, fc = r - r0, c - c0
        weight = (
            coarse[r0, c0] * (1 - fr) * (1 - fc)
            + coarse[r0 + 1, c0] * fr * (1 - fc)
            + coarse[r0, c0 + 1] * (1 - fr) * fc
            + coarse[r0 + 1, c0 + 1] * fr * fc
        )
    pal = np.asarray(colours, dtype=np.float64).reshape(2, 3)
    image = pal[0] * (1.0 - weight[..., None]) + pal[1] * weight[..., None]
    out: NDArray[np.uint8] = np.clip(np.rint(image * 255.0), 0, 255).astype(np.uint8)
    return out
