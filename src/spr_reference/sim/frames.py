"""Offscreen frames: robosuite 1.4's render call, with the geoms outside the camera's view left out.

On llvmpipe (``MUJOCO_GL=egl`` without a GPU) a LIBERO frame costs what its triangles cost: the
Panda arm and the scanned objects are about 300,000 mesh faces, each run through the vertex stage
and the 4x multisample rasteriser whatever the image size (a 16 px frame costs 80% of a 128 px
one; see ``docs/performance.md``). :func:`render_raw` makes the same MuJoCo calls as
``MjSim.render`` (``mjv_updateScene``, ``mjr_render``, ``mjr_readPixels``, under robosuite's render
lock, in the simulator's own GL context), except that geoms whose bounding sphere lies wholly
outside the camera's view frustum are hidden from the scene first. A geom outside the frustum
draws no fragment, and the other geoms keep their order, so **the pixels are bit-identical**;
only the work on the hidden geoms' triangles is saved (the wrist camera sees a sixth of the
scene's geoms).

Culling is skipped (every geom drawn) whenever a hidden geom could still show: a light casting
shadows, a visible reflective plane or box with reflections on, a camera with a physical sensor
size, or no hidden geom group left in the render options. ``render_raw(..., cull=False)`` is the
unculled call, for comparisons.

:func:`set_offscreen_samples` changes the multisample count of the offscreen frames (which does
change the pixels).

Example:
    >>> rgb = render_raw(env.sim, "agentview", 128, 128)  # doctest: +SKIP
    >>> rgb.shape  # doctest: +SKIP
    (128, 128, 3)
"""

from __future__ import annotations

import math
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

__all__ = ["CULL_MARGIN", "cullable", "outside_view", "render_raw", "set_offscreen_samples"]

CULL_MARGIN: Final = 0.02
"""Metres added to every bounding sphere before the frustum test (keeps the test conservative)."""
_PLANE: Final = 0  # mjtGeom.mjGEOM_PLANE
_BOX: Final = 6  # mjtGeom.mjGEOM_BOX


def cullable(model: Any, scene: Any, options: Any, camera_id: int) -> int | None:
    """The geom group culled geoms can be moved to, or ``None`` when culling could change pixels.

    Args:
        model: the raw ``mujoco.MjModel``.
        scene: the ``mujoco.MjvScene`` (its render flags are read).
        options: the ``mujoco.MjvOption`` (its geom groups are read).
        camera_id: the fixed camera rendered.
    """
    import mujoco

    flags = scene.flags
    if flags[mujoco.mjtRndFlag.mjRND_SHADOW] and np.any(model.light_castshadow):
        return None  # a geom out of view can cast a shadow into it
    if model.cam_sensorsize[camera_id].any():
        return None  # the frustum then comes from the sensor, not fovy
    groups = np.asarray(options.geomgroup)
    shown = groups[np.clip(model.geom_group, 0, len(groups) - 1)] != 0
    if flags[mujoco.mjtRndFlag.mjRND_REFLECTION] and model.nmat:
        mat = model.geom_matid
        reflective = (mat >= 0) & (model.mat_reflectance[np.maximum(mat, 0)] > 0)
        mirror = (model.geom_type == _PLANE) | (model.geom_type == _BOX)
        if np.any(reflective & mirror & shown):
            return None  # a mirrored geom can show although the geom itself is out of view
    hidden = np.flatnonzero(groups == 0)
    return int(hidden[-1]) if len(hidden) else None


def outside_view(model: Any, data: Any, camera_id: int, aspect: float) -> NDArray[np.bool_]:
    """Which geoms lie wholly outside the view frustum of fixed camera ``camera_id``.

    A geom is outside when its bounding sphere (``geom_rbound`` plus :data:`CULL_MARGIN`) is
    entirely behind the camera or beyond one of the four side planes of the frustum (vertical
    field of view ``cam_fovy``, horizontal from ``aspect`` = width / height). Geoms without a
    bounding sphere (planes, ``rbound == 0``) are never outside.
    """
    rotation = data.cam_xmat[camera_id].reshape(3, 3)  # columns: camera x right, y up, z back
    rel = (data.geom_xpos - data.cam_xpos[camera_id]) @ rotation
    radius = model.geom_rbound + CULL_MARGIN
    ahead = -rel[:, 2]
    tan_y = math.tan(math.radians(float(model.cam_fovy[camera_id])) / 2)
    tan_x = tan_y * aspect
    beyond_x = (np.abs(rel[:, 0]) - ahead * tan_x) / math.sqrt(1 + tan_x * tan_x) > radius
    beyond_y = (np.abs(rel[:, 1]) - ahead * tan_y) / math.sqrt(1 + tan_y * tan_y) > radius
    out: NDArray[np.bool_] = ((ahead < -radius) | beyond_x | beyond_y) & (model.geom_rbound > 0)
    return out


def render_raw(
    sim: Any, camera: str, width: int, height: int, *, depth: bool = False, cull: bool = True
) -> Any:
    """Render ``camera`` of a robosuite 1.4 ``MjSim`` as ``sim.render`` does (raw, bottom-up).

    Args:
        sim: the simulator (its offscreen render context is used and made current).
        camera: a fixed camera's name.
        width: image width in pixels.
        height: image height in pixels.
        depth: also return the normalised z-buffer, as ``sim.render(depth=True)``.
        cull: hide geoms outside the view first (bit-identical pixels; see the module docstring).

    Returns:
        The ``(height, width, 3)`` uint8 image, or ``(image, zbuffer)`` when ``depth``.
    """
    import mujoco
    from robosuite.utils.binding_utils import _MjSim_render_lock

    context = sim._render_context_offscreen
    model = sim.model._model
    camera_id = sim.model.camera_name2id(camera)
    with _MjSim_render_lock:
        # With several envs in one process another env's GL context may be current (robosuite
        # 1.4 makes a context current only when it creates it).
        context.gl_ctx.make_current()
        if width > context.con.offWidth or height > context.con.offHeight:
            context.update_offscreen_size(
                max(width, model.vis.global_.offwidth), max(height, model.vis.global_.offheight)
            )
        context.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        context.cam.fixedcamid = camera_id
        group = cullable(model, context.scn, context.vopt, camera_id) if cull else None
        groups = None
        if group is not None:
            out = outside_view(model, sim.data._data, camera_id, width / height)
            if out.any():
                groups = model.geom_group.copy()
                model.geom_group[out] = group
        try:
            mujoco.mjv_updateScene(
                model,
                sim.data._data,
                context.vopt,
                context.pert,
                context.cam,
                mujoco.mjtCatBit.mjCAT_ALL,
                context.scn,
            )
        finally:
            if groups is not None:
                model.geom_group[:] = groups
        mujoco.mjr_render(mujoco.MjrRect(0, 0, width, height), context.scn, context.con)
        return context.read_pixels(width, height, depth=depth)


def set_offscreen_samples(sim: Any, samples: int) -> None:
    """Render ``sim``'s offscreen frames with ``samples`` multisamples per pixel from now on.

    Sets the model's ``vis.quality.offsamples``; MuJoCo reads it when it makes a render context,
    so an offscreen context that already exists is made again (its buffers at the current offscreen
    size, the model's current textures uploaded), under robosuite's render lock and in the
    simulator's own GL context. A simulator without a renderer yet makes its context with it.

    Args:
        sim: a robosuite 1.4 ``MjSim``.
        samples: multisamples per pixel (``0``: none; the GL driver may round it up).
    """
    from robosuite.utils.binding_utils import _MjSim_render_lock

    sim.model._model.vis.quality.offsamples = samples
    context = getattr(sim, "_render_context_offscreen", None)
    if context is None or getattr(context, "gl_ctx", None) is None:
        return
    with _MjSim_render_lock:
        context.gl_ctx.make_current()
        context.con.free()  # in this GL context: the old context's buffers, not another env's
        context._set_mujoco_context_and_buffers()
