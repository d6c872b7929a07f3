"""Writing textures into a live MuJoCo model and restoring them (the harness side of texture swaps).

A texture lives in ``model.tex_data`` (``tex_height x tex_width x tex_nchannel`` bytes from
``tex_adr``), and the renderer keeps its own copy on the GPU from when its context was made:
:class:`TextureStore` overwrites the bytes, uploads them with ``mujoco.mjr_uploadTexture`` (the
offscreen context made current first) and keeps the originals, which :meth:`TextureStore.restore`
writes and uploads back.

The patterns themselves are drawn by :mod:`spr_reference.conditions.textures`.

Example:
    >>> store.write(env.sim, surface_textures(env.sim.model, "table")[0], image)  # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

__all__ = ["TextureStore", "surface_textures"]

_ROLE_RGB: Final = 1  # mjTEXROLE_RGB: MuJoCo >= 3.2 gives each material one texture per role


def _raw(model: Any) -> Any:
    return getattr(model, "_model", model)


def surface_textures(model: Any, surface: str) -> list[int]:
    """Ids of the colour textures of the materials of geoms whose name, or whose body's name,
    contains ``surface`` (LIBERO leaves some visual geoms unnamed)."""
    import mujoco

    m = _raw(model)
    found: list[int] = []
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])) or ""
        mat = int(m.geom_matid[g])
        if (surface not in name and surface not in body) or mat < 0:
            continue
        roles = np.atleast_1d(m.mat_texid[mat])
        tex = int(roles[_ROLE_RGB] if roles.size > _ROLE_RGB else roles[0])
        if tex >= 0 and tex not in found:
            found.append(tex)
    return found


class TextureStore:
    """Overwrite textures of a live model (and the renderer's copies); restore the originals."""

    def __init__(self) -> None:
        self._saved: dict[int, NDArray[np.uint8]] = {}

    @property
    def modified(self) -> tuple[int, ...]:
        """Ids of the textures written since the last :meth:`restore`."""
        return tuple(self._saved)

    @staticmethod
    def shape(sim: Any, texid: int) -> tuple[int, int, int]:
        """``(height, width, channels)`` of texture ``texid``."""
        m = _raw(sim.model)
        return int(m.tex_height[texid]), int(m.tex_width[texid]), int(m.tex_nchannel[texid])

    def write(self, sim: Any, texid: int, image: NDArray[np.uint8]) -> None:
        """Write an RGB ``(height, width, 3)`` image into texture ``texid`` and upload it.

        Raises:
            ValueError: the image does not have the texture's height and width.
        """
        m = _raw(sim.model)
        h, w, c = self.shape(sim, texid)
        if image.shape[:2] != (h, w):
            raise ValueError(f"texture {texid} is {h}x{w}, actual image shape: {tuple(image.shape)}")
        pixels = np.asarray(image, dtype=np.uint8)[..., :3]
        if c == 4:
            pixels = np.concatenate([pixels, np.full((h, w, 1), 255, dtype=np.uint8)], axis=-1)
        elif c == 1:
            pixels = pixels.mean(axis=-1, keepdims=True).astype(np.uint8)
        elif c != 3:
            raise ValueError(f"texture {texid} has {c} channels; only 1, 3 or 4 are supported")
        start = int(m.tex_adr[texid])
        view = m.tex_data[start : start + h * w * c]
        if texid not in self._saved:
            self._saved[texid] = np.array(view)
        view[...] = pixels.reshape(-1)
        _upload(sim, texid)

    def restore(self, sim: Any) -> None:
        """Write back and upload every texture changed since the last restore."""
        m = _raw(sim.model)
        for texid, original in self._saved.items():
            start = int(m.tex_adr[texid])
            m.tex_data[start : start + original.size] = original
            _upload(sim, texid)
        self._saved.clear()

    def forget(self) -> None:
        """Drop the saved originals (after the model was rebuilt from its MJCF)."""
        self._saved.clear()


def _upload(sim: Any, texid: int) -> None:
    import mujoco

    context = getattr(sim, "_render_context_offscreen", None)
    if context is None:
        return  # no renderer yet: it will upload the model's textures when it is made
    context.gl_ctx.make_current()
    mujoco.mjr_uploadTexture(_raw(sim.model), context.con, texid)
