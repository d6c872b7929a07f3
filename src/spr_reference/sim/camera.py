"""Camera projection and the one image orientation used everywhere in the harness.

**Orientation convention.** MuJoCo renders bottom-up images (OpenGL: row 0 is the bottom of the
view). LIBERO policies (OpenVLA, MolmoAct, SPR) see those images *turned 180 degrees*,
``raw[::-1, ::-1]``; the harness does the same for every policy and wrist image it returns, and
every projected point refers to that orientation. Coordinates are ``x`` = column, ``y`` = row, with
``(0, 0)`` the top-left pixel of the turned image.

**Depth.** :func:`render_with_depth` renders the policy image and its depth map in one MuJoCo
render call; the depth map gets the same 180-degree turn, so ``depth[r, c]`` belongs to pixel
``image[r, c]``. Depth is *metric*: the distance in metres along the camera's viewing axis (the
``depth`` of :class:`ProjectedPoint`, not the Euclidean distance), converted from MuJoCo's normalised
z-buffer with the model's clip planes (:func:`depth_to_metres`).

**Model grid.** Plan points live on the 256 x 256 image the model sees: a point is reported both in
pixels of the rendered image (floats, any size) and on that grid (integers in ``[0, 255]``,
``floor(col * 256 / width)``). A point behind the camera or outside the image is reported with
``visible=False``; nothing is silently clipped.

Example:
    >>> import numpy as np
    >>> to_policy_image(np.arange(4).reshape(2, 2, 1))[..., 0].tolist()
    [[3, 2], [1, 0]]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from progress_monitor import Point
from spr_reference.sim.frames import render_raw

__all__ = [
    "GRID_SIZE",
    "IMAGE_ORIENTATION",
    "CameraModel",
    "ProjectedPoint",
    "depth_to_metres",
    "free_render_context",
    "project",
    "render_with_depth",
    "to_policy_image",
]

IMAGE_ORIENTATION: Final = "rot180"
"""The orientation of every image the harness hands out: MuJoCo's raw render turned 180 degrees."""
GRID_SIZE: Final = 256
"""Side of the square image the model sees; plan points are integers in ``[0, GRID_SIZE - 1]``."""
COORD_MAX: Final = GRID_SIZE - 1


def to_policy_image(raw: NDArray[Any]) -> NDArray[Any]:
    """Turn a raw (bottom-up) MuJoCo render into the policy orientation (rotated 180 degrees)."""
    return np.ascontiguousarray(raw[::-1, ::-1])


def depth_to_metres(sim: Any, zbuffer: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
    """Metric depth (metres along the viewing axis) of a normalised MuJoCo z-buffer in ``[0, 1]``.

    The clip planes are ``znear * extent`` and ``zfar * extent`` of the model (``sim.model.vis.map``,
    ``sim.model.stat.extent``), as in robosuite's ``camera_utils.get_real_depth_map`` (which asserts
    instead of clipping).
    """
    extent = float(sim.model.stat.extent)
    near = float(sim.model.vis.map.znear) * extent
    far = float(sim.model.vis.map.zfar) * extent
    z = np.clip(np.asarray(zbuffer, dtype=np.float64), 0.0, 1.0)
    return np.asarray(near / (1.0 - z * (1.0 - near / far)), dtype=np.float32)


def render_with_depth(
    env: Any, camera: str | None = None, size: int | None = None
) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """Render ``camera`` of a harness env (default: the policy camera) with its metric depth map.

    One render call gives both; both come back in the policy orientation and untransformed (no
    perturbation or image transform), the image equal to ``env.render(camera, size)``.

    Args:
        env: a :class:`~spr_reference.sim.env.SimEnv` (its ``sim`` and ``config`` are used).
        camera: camera name (default ``env.config.camera``).
        size: image side in pixels (default ``env.config.image_size``).

    Returns:
        ``(image, depth)``: ``(size, size, 3)`` uint8 and ``(size, size)`` float32 metres.
    """
    side = size or env.config.image_size
    sim = env.sim
    rgb, zbuffer = render_raw(sim, camera or env.config.camera, side, side, depth=True)
    return to_policy_image(rgb), to_policy_image(depth_to_metres(sim, zbuffer))


@dataclass(frozen=True, slots=True)
class ProjectedPoint:
    """A world point seen through a camera, in the policy orientation.

    Attributes:
        col: column in pixels of the rendered image (float; pixel ``i`` spans ``[i, i + 1)``).
        row: row in pixels of the rendered image (float).
        depth: distance along the viewing axis in metres (negative: behind the camera).
        width: rendered image width in pixels.
        height: rendered image height in pixels.
    """

    col: float
    row: float
    depth: float
    width: int
    height: int

    @property
    def visible(self) -> bool:
        """Whether the point is in front of the camera and inside the image."""
        return self.depth > 0 and 0 <= self.col < self.width and 0 <= self.row < self.height

    @property
    def pixel(self) -> tuple[int, int] | None:
        """Integer ``(col, row)`` of the pixel holding the point, or ``None`` when not visible."""
        if not self.visible:
            return None
        return int(self.col), int(self.row)

    @property
    def grid(self) -> Point | None:
        """The point on the 256 x 256 model grid, or ``None`` when not visible."""
        if not self.visible:
            return None
        return Point(
            min(COORD_MAX, int(self.col * GRID_SIZE / self.width)),
            min(COORD_MAX, int(self.row * GRID_SIZE / self.height)),
        )

    def clamped_grid(self) -> Point:
        """The model-grid point, clamped to the image border when outside (for plan targets)."""
        if self.depth <= 0:
            # Behind the camera the projection mirrors; the image centre is the honest fallback.
            return Point(GRID_SIZE // 2, GRID_SIZE // 2)
        x = math.floor(self.col * GRID_SIZE / self.width)
        y = math.floor(self.row * GRID_SIZE / self.height)
        return Point(min(max(x, 0), COORD_MAX), min(max(y, 0), COORD_MAX))


@dataclass(frozen=True, slots=True)
class CameraModel:
    """A pinhole camera: world pose and vertical field of view, read from a MuJoCo model.

    Attributes:
        position: camera origin in world coordinates, shape ``(3,)``.
        rotation: camera-to-world rotation (columns: camera x right, y up, z backwards), ``(3, 3)``.
        fovy_deg: vertical field of view in degrees.
    """

    position: NDArray[np.float64]
    rotation: NDArray[np.float64]
    fovy_deg: float

    @classmethod
    def from_sim(cls, sim: Any, camera: str) -> CameraModel:
        """Read camera ``camera`` from a robosuite ``MjSim`` (after ``forward``)."""
        try:
            cam_id = sim.model.camera_name2id(camera)
        except ValueError as err:
            raise ValueError(f"camera {camera!r} is not in the scene: {err}") from None
        return cls(
            position=np.array(sim.data.cam_xpos[cam_id], dtype=np.float64),
            rotation=np.array(sim.data.cam_xmat[cam_id], dtype=np.float64).reshape(3, 3),
            fovy_deg=float(sim.model.cam_fovy[cam_id]),
        )

    def project_many(
        self, points: NDArray[np.floating[Any]], width: int, height: int
    ) -> list[ProjectedPoint]:
        """Project world points of shape ``(n, 3)`` into a ``width`` x ``height`` policy image."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        cam = (pts - self.position) @ self.rotation  # world -> camera frame, R^T (p - c)
        depth = -cam[:, 2]
        focal = 0.5 * height / math.tan(math.radians(self.fovy_deg) / 2)
        safe = np.where(np.abs(depth) < 1e-9, 1e-9, depth)
        col_up = 0.5 * width + focal * cam[:, 0] / safe
        row_up = 0.5 * height - focal * cam[:, 1] / safe
        # Raw render = vertically flipped upright view; turning it 180 degrees keeps the upright
        # rows and mirrors the columns.
        cols = width - col_up
        return [
            ProjectedPoint(float(c), float(r), float(d), width, height)
            for c, r, d in zip(cols, row_up, depth, strict=True)
        ]

    def project(self, point: NDArray[np.floating[Any]], width: int, height: int) -> ProjectedPoint:
        """Project one world point (shape ``(3,)``)."""
        return self.project_many(np.asarray(point)[None], width, height)[0]


def project(
    sim: Any, camera: str, point: NDArray[np.floating[Any]], width: int, height: int
) -> ProjectedPoint:
    """Project a world point through ``camera`` of ``sim`` into a ``width`` x ``height`` policy image."""
    return CameraModel.from_sim(sim, camera).project(point, width, height)


def free_render_context(sim: Any) -> None:
    """Free ``sim``'s offscreen MuJoCo render context *in its own GL context*.

    robosuite 1.4 frees a render context when the simulator is garbage-collected, calling
    ``mjr_freeContext`` in whatever GL context is current: with several envs in one process,
    that is another env's, whose textures and buffers with the same GL ids are deleted instead
    (its images turn to garbage). Call this before closing or rebuilding a simulator; freeing
    twice is harmless (the freed context is zeroed).
    """
    context = getattr(sim, "_render_context_offscreen", None)
    if context is None or getattr(context, "gl_ctx", None) is None:
        return
    context.gl_ctx.make_current()
    context.con.free()
