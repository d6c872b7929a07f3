"""The ``spr-demos`` HDF5 demonstration format: its layout, the types it reads into, and the
reader that validates it. The writing side (:class:`~spr_reference.sim.recording.DemoWriter`,
:class:`~spr_reference.sim.recording.DemoRecorder`) is in :mod:`spr_reference.sim.recording`.

Layout (``FORMAT = "spr-demos"``, ``FORMAT_VERSION = 1``)::

    /data                      attrs: format, format_version, total, task, instruction,
                                      env_args (JSON: task and env settings), image_orientation
    /data/demo_<i>             attrs: num_samples, success, init_state, instruction[, init_seed]
        states      (N, S)  float64   flattened MuJoCo state before each action
        actions     (N, 7)  float64   executed actions
        dones       (N,)    uint8     1 at the last step of a successful demo
        obs/eef_pos        (N, 3)  float64   grip-site position
        obs/eef_quat       (N, 4)  float64
        obs/gripper_qpos   (N, 2)  float64   finger joints (the gripper state)
        obs/joint_pos      (N, 7)  float64
        obs/grip_pixel     (N, 2)  int16     grip site on the 256 grid (x, y); -1 when off-screen
        obs/agentview_image (N, H, W, 3) uint8   only when images were recorded
        obs/agentview_depth (N, H, W)    float16  metric depth of the policy camera, metres along
                                                  the viewing axis, same size and orientation as
                                                  the policy image (``--depth``; float32 also read)
        obs/eye_in_hand_image (N, H, W, 3) uint8  wrist camera ``robot0_eye_in_hand``, same size
                                                  and orientation as the policy image (``--wrist``)
    /failed/demo_<i>           the same, for kept failures (``keep_failed``)

The depth and wrist datasets are optional: files without them (every file written before they
existed) read as before, and the reader checks them when present (shape, dtype, finite positive
depth, the policy image's size). Depth is rendered in the same MuJoCo call as the policy image
(:func:`spr_reference.sim.camera.render_with_depth`); float16 keeps about 1-2 mm of resolution
below 2.5 m.

Example:
    >>> demos = read_demos("demos.hdf5")  # doctest: +SKIP
    >>> demos.demos[0].actions.shape  # doctest: +SKIP
    (120, 7)
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from progress_monitor._extras import install_hint

__all__ = [
    "DEPTH_KEY",
    "FORMAT",
    "FORMAT_VERSION",
    "IMAGE_KEY",
    "WRIST_CAMERA",
    "WRIST_KEY",
    "Demo",
    "DemoFile",
    "DemoFileError",
    "read_demos",
]

FORMAT: Final = "spr-demos"
FORMAT_VERSION: Final = 1
_OBS_WIDTHS: Final = {"eef_pos": 3, "eef_quat": 4, "gripper_qpos": 2, "joint_pos": 7, "grip_pixel": 2}
IMAGE_KEY: Final = "agentview_image"
DEPTH_KEY: Final = "agentview_depth"
WRIST_KEY: Final = "eye_in_hand_image"
WRIST_CAMERA: Final = "robot0_eye_in_hand"
_FRAME_KEYS: Final = (IMAGE_KEY, DEPTH_KEY, WRIST_KEY)
_DEPTH_DTYPES: Final = (np.dtype(np.float16), np.dtype(np.float32))


def _h5py() -> Any:
    try:
        import h5py
    except ImportError:
        raise ImportError(f"recording demos needs h5py: {install_hint('sim')}") from None
    return h5py


class DemoFileError(ValueError):
    """A demonstration file is missing, truncated or not in the expected layout.

    Attributes:
        path: the file.
        where: the HDF5 path of the problem (``"/data/demo_3/actions"``), ``"/"`` for the file's
            root, or ``""`` when the problem is the file itself (missing, not HDF5).
    """

    def __init__(self, path: str | os.PathLike[str], where: str, detail: str) -> None:
        self.path = str(path)
        self.where = where
        self.detail = detail
        super().__init__(f"{self.path}: {where}: {detail}" if where else f"{self.path}: {detail}")


@dataclass(frozen=True, slots=True)
class Demo:
    """One recorded demonstration (arrays as stored; see the module docstring)."""

    name: str
    states: NDArray[np.float64]
    actions: NDArray[np.float64]
    dones: NDArray[np.uint8]
    obs: dict[str, NDArray[Any]]
    success: bool
    init_state: int
    instruction: str
    init_seed: int | None = None  # a fresh initial state's seed (then init_state is -1)

    @property
    def num_samples(self) -> int:
        """Number of steps (actions)."""
        return int(self.actions.shape[0])


@dataclass(frozen=True, slots=True)
class DemoFile:
    """A validated demonstration file."""

    path: str
    task: str
    instruction: str
    env_args: dict[str, Any]
    demos: tuple[Demo, ...]
    failed: tuple[Demo, ...] = ()

    def __len__(self) -> int:
        return len(self.demos)


def _check(cond: bool, path: str | os.PathLike[str], where: str, detail: str) -> None:
    if not cond:
        raise DemoFileError(path, where, detail)


def _read_demo(path: str | os.PathLike[str], where: str, group: Any) -> Demo:
    for key in ("states", "actions", "dones", "obs"):
        _check(key in group, path, where, f"missing {key!r}")
    attrs = group.attrs
    for key in ("num_samples", "success", "init_state", "instruction"):
        _check(key in attrs, path, where, f"missing attribute {key!r}")
    n = int(attrs["num_samples"])
    actions = np.asarray(group["actions"][()])
    _check(
        actions.ndim == 2 and actions.shape[1] == 7,
        path,
        f"{where}/actions",
        f"must have shape (N, 7), actual shape: {actions.shape}",
    )
    _check(
        actions.shape[0] == n, path, f"{where}/actions", f"has {actions.shape[0]} rows but num_samples is {n}"
    )
    _check(bool(np.all(np.isfinite(actions))), path, f"{where}/actions", "contains NaN or infinite values")
    states = np.asarray(group["states"][()])
    _check(
        states.ndim == 2 and states.shape[0] == n,
        path,
        f"{where}/states",
        f"must have {n} rows, actual shape: {states.shape}",
    )
    dones = np.asarray(group["dones"][()])
    _check(
        dones.shape == (n,), path, f"{where}/dones", f"must have shape ({n},), actual shape: {dones.shape}"
    )
    obs: dict[str, NDArray[Any]] = {}
    for key, width in _OBS_WIDTHS.items():
        _check(key in group["obs"], path, f"{where}/obs", f"missing {key!r}")
        value = np.asarray(group["obs"][key][()])
        _check(
            value.shape == (n, width),
            path,
            f"{where}/obs/{key}",
            f"must have shape ({n}, {width}), actual shape: {value.shape}",
        )
        obs[key] = value
    if IMAGE_KEY in group["obs"]:
        images = group["obs"][IMAGE_KEY]
        _check(
            images.ndim == 4 and images.shape[0] == n and images.shape[3] == 3 and images.dtype == np.uint8,
            path,
            f"{where}/obs/{IMAGE_KEY}",
            f"must be uint8 (N, H, W, 3), actual: {images.shape} {images.dtype}",
        )
        obs[IMAGE_KEY] = np.asarray(images[()])
    for key, value in _read_optional_frames(path, where, group["obs"], n, obs.get(IMAGE_KEY)).items():
        obs[key] = value
    return Demo(
        name=where.rsplit("/", 1)[-1],
        states=states,
        actions=actions,
        dones=dones,
        obs=obs,
        success=bool(attrs["success"]),
        init_state=int(attrs["init_state"]),
        instruction=str(attrs["instruction"]),
        init_seed=int(attrs["init_seed"]) if "init_seed" in attrs else None,
    )


def _read_optional_frames(
    path: str | os.PathLike[str], where: str, group: Any, n: int, images: NDArray[np.uint8] | None
) -> dict[str, NDArray[Any]]:
    """The depth and wrist datasets of one demo's ``obs`` group, validated (absent ones left out)."""
    out: dict[str, NDArray[Any]] = {}
    size = None if images is None else tuple(images.shape[1:3])
    if DEPTH_KEY in group:
        depth = group[DEPTH_KEY]
        at = f"{where}/obs/{DEPTH_KEY}"
        _check(
            depth.ndim == 3 and depth.shape[0] == n and depth.dtype in _DEPTH_DTYPES,
            path,
            at,
            f"must be float16 or float32 ({n}, H, W), actual: {depth.shape} {depth.dtype}",
        )
        _check(
            size is None or tuple(depth.shape[1:]) == size,
            path,
            at,
            f"must match the policy image size {size}, actual: {tuple(depth.shape[1:])}",
        )
        values = np.asarray(depth[()])
        _check(
            bool(np.all(np.isfinite(values)) and np.all(values > 0)),
            path,
            at,
            "must hold finite positive distances (metres)",
        )
        out[DEPTH_KEY] = values
    if WRIST_KEY in group:
        wrist = group[WRIST_KEY]
        at = f"{where}/obs/{WRIST_KEY}"
        _check(
            wrist.ndim == 4 and wrist.shape[0] == n and wrist.shape[3] == 3 and wrist.dtype == np.uint8,
            path,
            at,
            f"must be uint8 ({n}, H, W, 3), actual: {wrist.shape} {wrist.dtype}",
        )
        _check(
            size is None or tuple(wrist.shape[1:3]) == size,
            path,
            at,
            f"must match the policy image size {size}, actual: {tuple(wrist.shape[1:3])}",
        )
        out[WRIST_KEY] = np.asarray(wrist[()])
    return out


def read_demos(path: str | os.PathLike[str]) -> DemoFile:
    """Read and validate a demonstration file.

    Raises:
        DemoFileError: the file is missing, unreadable (e.g. truncated), of another format, or
            inconsistent; the message names the file and the HDF5 path of the problem.
    """
    h5py = _h5py()
    if not Path(path).is_file():
        raise DemoFileError(path, "", "no such file" if not Path(path).exists() else "not a file")
    try:
        handle = h5py.File(path, "r")
    except OSError as err:
        raise DemoFileError(path, "", f"not a readable HDF5 file ({err})") from None
    with handle:
        _check("data" in handle, path, "/", "missing group '/data' (not an spr-demos file)")
        attrs = handle["data"].attrs
        _check(
            attrs.get("format") == FORMAT,
            path,
            "/data",
            f"format must be {FORMAT!r}, actual value: {attrs.get('format')!r}",
        )
        version = int(attrs.get("format_version", -1))
        _check(
            version == FORMAT_VERSION,
            path,
            "/data",
            f"format_version must be {FORMAT_VERSION}, actual value: {version}",
        )
        try:
            env_args = json.loads(str(attrs.get("env_args", "{}")))
        except json.JSONDecodeError as err:
            raise DemoFileError(path, "/data", f"env_args is not valid JSON ({err})") from None
        groups: dict[str, tuple[Demo, ...]] = {}
        for top in ("data", "failed"):
            if top not in handle:
                groups[top] = ()
                continue
            names = sorted(
                handle[top], key=lambda s: int(s.split("_")[-1]) if s.split("_")[-1].isdigit() else -1
            )
            for name in names:
                _check(
                    name.startswith("demo_") and name[5:].isdigit(),
                    path,
                    f"/{top}/{name}",
                    "unexpected member (only demo_<i> groups are allowed)",
                )
            try:
                groups[top] = tuple(_read_demo(path, f"/{top}/{name}", handle[top][name]) for name in names)
            except (OSError, KeyError) as err:
                raise DemoFileError(path, f"/{top}", f"unreadable member ({err})") from None
        total = int(attrs.get("total", -1))
        _check(
            total == len(groups["data"]),
            path,
            "/data",
            f"attribute total is {total} but the file holds {len(groups['data'])} demos",
        )
        return DemoFile(
            path=str(path),
            task=str(attrs.get("task", "")),
            instruction=str(attrs.get("instruction", "")),
            env_args=env_args,
            demos=groups["data"],
            failed=groups["failed"],
        )
