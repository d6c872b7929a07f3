"""The plain in-memory demonstration every source is turned into before curation.

Coordinates: a *grid* point is ``(x, y)`` = (column, row) on the 256 x 256 image the model sees,
as floats before discretisation. A camera pixel ``(col, row)`` of a ``width`` x ``height`` image maps
to the grid as ``col * 256 / width``, ``row * 256 / height`` (the harness's convention, see
:mod:`spr_reference.sim.camera`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Final, Literal

import numpy as np
from numpy.typing import NDArray

from spr_reference.curation.errors import CurationError

__all__ = ["GRID_SIZE", "CameraProjection", "DemoEpisode", "GoalSpec", "TaskStructure"]

GRID_SIZE: Final = 256
"""Side of the model grid; discrete points are integers in ``[0, GRID_SIZE - 1]``."""


@dataclass(frozen=True, slots=True)
class GoalSpec:
    """One pick-and-place goal in human words: put ``obj`` ``relation`` ``target``.

    Args:
        relation: ``"on"``, ``"in"`` or ``"lift"`` (no target).
        obj: the object's human name (``"black bowl"``).
        target: the target's human name (``"plate"``), ``None`` for ``"lift"``.

    Example:
        >>> GoalSpec("on", "black bowl", "plate").relation
        'on'
    """

    relation: Literal["on", "in", "lift"]
    obj: str
    target: str | None = None

    def __post_init__(self) -> None:
        if self.relation not in ("on", "in", "lift"):
            raise ValueError(f"relation must be 'on', 'in' or 'lift', actual value: {self.relation!r}")
        if self.relation != "lift" and not self.target:
            raise ValueError(f"a {self.relation!r} goal needs a target, actual value: {self.target!r}")


@dataclass(frozen=True, slots=True)
class TaskStructure:
    """The goals of a task, in the order the demonstration achieves them.

    Example:
        >>> TaskStructure((GoalSpec("lift", "red cube"),)).goals[0].obj
        'red cube'
    """

    goals: tuple[GoalSpec, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "goals", tuple(self.goals))


@dataclass(frozen=True, slots=True)
class CameraProjection:
    """A pinhole projection: a ``(3, 4)`` matrix taking homogeneous world points to pixels.

    ``matrix @ [x, y, z, 1] = [col * w, row * w, w]`` with ``w > 0`` in front of the camera,
    ``(col, row)`` in pixels of a ``width`` x ``height`` image in the orientation the policy sees.

    Example:
        >>> cam = CameraProjection(np.array([[1., 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]]), 128, 128)
        >>> cam.to_grid(np.array([[64.0, 32.0, 0.0]])).tolist()
        [[128.0, 64.0]]
    """

    matrix: NDArray[np.float64]
    width: int
    height: int

    def __post_init__(self) -> None:
        m = np.asarray(self.matrix, dtype=np.float64)
        if m.shape == (4, 4):  # a full camera transform: drop the depth row
            m = m[[0, 1, 3]]
        if m.shape != (3, 4) or not np.all(np.isfinite(m)):
            raise ValueError(f"camera matrix must be a finite (3, 4) array, actual shape: {m.shape}")
        if self.width < 1 or self.height < 1:
            raise ValueError(f"image size must be positive, actual value: {self.width} x {self.height}")
        object.__setattr__(self, "matrix", m)

    @classmethod
    def from_camera_model(cls, camera: Any, width: int, height: int) -> CameraProjection:
        """The matrix of a harness :class:`~spr_reference.sim.camera.CameraModel` (same pixels)."""
        rot = np.asarray(camera.rotation, dtype=np.float64)
        pos = np.asarray(camera.position, dtype=np.float64)
        focal = 0.5 * height / np.tan(np.radians(float(camera.fovy_deg)) / 2)
        intrinsics = np.array([[-focal, 0.0, -0.5 * width], [0.0, -focal, -0.5 * height], [0.0, 0.0, -1.0]])
        extrinsics = np.hstack([rot.T, (-rot.T @ pos)[:, None]])
        return cls(intrinsics @ extrinsics, width, height)

    def to_pixels(self, points: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
        """Pixels ``(n, 2)`` as ``(col, row)`` of world points ``(n, 3)``; NaN behind the camera."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        hom = np.hstack([pts, np.ones((len(pts), 1))]) @ self.matrix.T
        w = hom[:, 2:3]
        with np.errstate(divide="ignore", invalid="ignore"):
            pix = np.where(w > 1e-9, hom[:, :2] / w, np.nan)
        return pix

    def to_grid(self, points: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
        """Grid points ``(n, 2)`` (floats, may lie outside ``[0, 256)``) of world points ``(n, 3)``."""
        scale = np.array([GRID_SIZE / self.width, GRID_SIZE / self.height])
        return np.asarray(self.to_pixels(points) * scale, dtype=np.float64)


@dataclass(frozen=True)
class DemoEpisode:
    """One demonstration, in memory. Validated on construction.

    Args:
        demo_id: a name for messages and records (``"demo_3"``).
        instruction: the task instruction.
        actions: ``(T, 7)`` actions ``[dx, dy, dz, dax, day, daz, grip]``.
        gripper: ``(T,)`` gripper signal, *positive when closed* (a command in ``[-1, 1]`` or a
            closedness); ``None`` takes the gripper command ``actions[:, 6]``.
        frames: ``(T, H, W, 3)`` uint8 images in the policy orientation, or ``None``.
        grip_pixels: ``(T, 2)`` grip-site points on the model grid, ``(x, y)``; NaN where unknown
            (off-screen), filled in by the smoothing.
        grip_positions: ``(T, 3)`` grip-site world positions (with ``camera``), used when
            ``grip_pixels`` is ``None``.
        camera: the projection of ``grip_positions``.
        task: the task's goals, for description templates.
        meta: free JSON-ready extras copied into every record (task name, seed...).
        depth: ``(T, H, W)`` metric depth maps of the policy camera (metres along the viewing axis,
            finite, >= 0, the frames' orientation), or ``None``; quantised into each plan's depth
            codes (:mod:`spr_reference.curation.depth`).
        wrist_frames: ``(T, H, W, 3)`` uint8 wrist camera images, or ``None``; stored beside the
            frames in the records.
        gripper_width: ``(T,)`` distance between the fingers in metres (Panda: the two finger
            joints' ``q[0] - q[1]``), or ``None``; tells a grasp that held something from one that
            closed on nothing (:mod:`spr_reference.curation.regrasp`).

    Example:
        >>> ep = DemoEpisode("demo_0", "lift the cube", np.zeros((4, 7)), grip_pixels=np.zeros((4, 2)))
        >>> ep.length
        4
    """

    demo_id: str
    instruction: str
    actions: NDArray[np.float64]
    gripper: NDArray[np.float64] | None = None
    frames: NDArray[np.uint8] | None = None
    grip_pixels: NDArray[np.float64] | None = None
    grip_positions: NDArray[np.float64] | None = None
    camera: CameraProjection | None = None
    task: TaskStructure | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    depth: NDArray[np.floating[Any]] | None = None
    wrist_frames: NDArray[np.uint8] | None = None
    gripper_width: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        actions = _array(self, "actions", self.actions, 2)
        if actions.shape[0] < 1 or actions.shape[1] != 7:
            self._fail(f"actions must have shape (T, 7) with T >= 1, actual shape: {actions.shape}")
        object.__setattr__(self, "actions", actions)
        length = actions.shape[0]
        gripper = actions[:, 6].copy() if self.gripper is None else _array(self, "gripper", self.gripper, 1)
        object.__setattr__(self, "gripper", self._check_length("gripper", gripper, length))
        if self.frames is not None:
            frames = np.asarray(self.frames)
            if frames.ndim != 4 or frames.shape[3] != 3 or frames.dtype != np.uint8:
                self._fail(
                    f"frames must be a (T, H, W, 3) uint8 array, actual: {frames.shape} {frames.dtype}"
                )
            object.__setattr__(self, "frames", self._check_length("frames", frames, length))
        if self.wrist_frames is not None:
            wrist = np.asarray(self.wrist_frames)
            if wrist.ndim != 4 or wrist.shape[3] != 3 or wrist.dtype != np.uint8:
                self._fail(
                    f"wrist_frames must be a (T, H, W, 3) uint8 array, actual: {wrist.shape} {wrist.dtype}"
                )
            object.__setattr__(self, "wrist_frames", self._check_length("wrist_frames", wrist, length))
        if self.depth is not None:
            depth = np.asarray(self.depth)
            if depth.ndim != 3 or not np.issubdtype(depth.dtype, np.floating):
                self._fail(f"depth must be a (T, H, W) float array, actual: {depth.shape} {depth.dtype}")
            bad = ~(np.isfinite(depth) & (depth >= 0))
            if bad.any():
                self._fail("depth must be finite and >= 0 (metres)", frame=int(np.argwhere(bad)[0][0]))
            object.__setattr__(self, "depth", self._check_length("depth", depth, length))
        if self.grip_pixels is not None:
            pixels = _array(self, "grip_pixels", self.grip_pixels, 2, allow_nan=True)
            if pixels.shape[1] != 2:
                self._fail(f"grip_pixels must have shape (T, 2), actual shape: {pixels.shape}")
            object.__setattr__(self, "grip_pixels", self._check_length("grip_pixels", pixels, length))
        if self.grip_positions is not None:
            positions = _array(self, "grip_positions", self.grip_positions, 2)
            if positions.shape[1] != 3:
                self._fail(f"grip_positions must have shape (T, 3), actual shape: {positions.shape}")
            if self.camera is None:
                self._fail("grip_positions need a camera to project them")
            object.__setattr__(
                self, "grip_positions", self._check_length("grip_positions", positions, length)
            )
        if self.gripper_width is not None:
            width = _array(self, "gripper_width", self.gripper_width, 1)
            object.__setattr__(self, "gripper_width", self._check_length("gripper_width", width, length))
        if not isinstance(self.instruction, str) or not self.instruction.strip():
            self._fail(f"instruction must be a non-empty string, actual value: {self.instruction!r}")

    @property
    def length(self) -> int:
        """Number of frames ``T``."""
        return int(self.actions.shape[0])

    def _fail(self, detail: str, frame: int | None = None) -> None:
        raise CurationError(detail, demo=self.demo_id, frame=frame)

    def _check_length(self, name: str, value: NDArray[Any], length: int) -> NDArray[Any]:
        if value.shape[0] != length:
            self._fail(f"{name} must have {length} frames (one per action), actual: {value.shape[0]}")
        return value


def _array(
    episode: DemoEpisode, name: str, value: Sequence[Any] | NDArray[Any], ndim: int, allow_nan: bool = False
) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != ndim:
        raise CurationError(
            f"{name} must have {ndim} dimensions, actual shape: {arr.shape}", demo=episode.demo_id
        )
    bad = np.isinf(arr) if allow_nan else ~np.isfinite(arr)
    if bad.any():
        frame = int(np.argwhere(bad)[0][0])
        raise CurationError(f"{name} is not finite", demo=episode.demo_id, frame=frame)
    return arr
