"""The ``spr-demos`` HDF5 demonstration format: its layout, the types it reads into, and the
reader that validates it. The writing side (:class:`~spr_reference.demos.recording.DemoWriter`,
:class:`~spr_reference.demos.recording.DemoRecorder`) is in :mod:`spr_reference.demos.recording`.

Layout (``FORMAT = "spr-demos"``, ``FORMAT_VERSION = 1``)::

    /data                      attrs: format, format_version, total, task, instruction,
                                      env_args (JSON: task and env settings), image_orientation
    /data/demo_<i>             attrs: num_samples, success, init_state, instruction[, init_seed][, fault]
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

The ``fault`` attribute marks a recovery demo (``spr collect --faults``): JSON
``{"kind": <name in spr_reference.conditions.fault_kinds>, "spec": <the FaultSpec as JSON>,
"object": <object it concerns or null>, "step": <control step it fired, i.e. the first frame
whose action it altered or after which it moved the object; null if it never fired>,
"position": <the object's world position in metres at that frame (states[step]), or null>}``.
Demos without it carry no fault; :attr:`Demo.fault` reads it (``None`` when absent).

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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, NoReturn

import numpy as np
from numpy.typing import NDArray

from progress_monitor import install_hint
from spr_reference.demos.hdf5_checks import H5_READ_ERRORS, MAX_DIM, HDF5Reader, check_superblock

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
    fault: dict[str, Any] | None = None  # the injected fault (``spr collect --faults``), if any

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


def _failer(path: str | os.PathLike[str]) -> Callable[[str, str], NoReturn]:
    def fail(where: str, detail: str) -> NoReturn:
        raise DemoFileError(path, where, detail)

    return fail


def _finite(reader: HDF5Reader, value: NDArray[Any], where: str) -> NDArray[Any]:
    reader.check(bool(np.all(np.isfinite(value))), "contains NaN or infinite values", where)
    return value


def _read_demo(reader: HDF5Reader, where: str, group: Any) -> Demo:
    attrs = group.attrs
    n = reader.attr(attrs, "num_samples", int, where)
    reader.check(
        0 <= n <= MAX_DIM, f"attribute 'num_samples' must be in [0, {MAX_DIM}], actual value: {n}", where
    )
    success = reader.attr(attrs, "success", bool, where)
    init_state = reader.attr(attrs, "init_state", int, where)
    instruction = reader.attr(attrs, "instruction", str, where)
    init_seed = reader.attr(attrs, "init_seed", int, where, default=None)
    fault = _read_fault(reader, attrs, where)
    actions = _finite(
        reader, reader.array(group, "actions", (n, 7), "f", f"{where}/actions"), f"{where}/actions"
    )
    states = reader.array(group, "states", (n, None), "f", f"{where}/states")
    _finite(reader, states, f"{where}/states")
    dones = reader.array(group, "dones", (n,), "biu", f"{where}/dones")
    reader.check(bool(np.isin(dones, (0, 1)).all()), "must hold only 0 and 1", f"{where}/dones")
    group_obs = reader.member(group, "obs", "group")
    obs: dict[str, NDArray[Any]] = {}
    for key, width in _OBS_WIDTHS.items():
        at = f"{where}/obs/{key}"
        with reader.at(f"{where}/obs"):
            value = reader.array(group_obs, key, (n, width), "iu" if key == "grip_pixel" else "f", at)
        obs[key] = _finite(reader, value, at)
    pixels = obs["grip_pixel"]
    reader.check(
        bool(((pixels >= -1) & (pixels <= 255)).all()),
        "must hold values in [-1, 255]",
        f"{where}/obs/grip_pixel",
    )
    if IMAGE_KEY in group_obs:
        images = reader.member(group_obs, IMAGE_KEY, "dataset")
        reader.check(
            images.ndim == 4 and images.shape[0] == n and images.shape[3] == 3 and images.dtype == np.uint8,
            f"must be uint8 (N, H, W, 3), actual: {images.shape} {images.dtype}",
            f"{where}/obs/{IMAGE_KEY}",
        )
        obs[IMAGE_KEY] = reader.read(images, f"{where}/obs/{IMAGE_KEY}")
    for key, value in _read_optional_frames(reader, where, group_obs, n, obs.get(IMAGE_KEY)).items():
        obs[key] = value
    return Demo(
        name=where.rsplit("/", 1)[-1],
        states=states,
        actions=actions,
        dones=dones,
        obs=obs,
        success=success,
        init_state=init_state,
        instruction=instruction,
        init_seed=init_seed,
        fault=fault,
    )


def _read_fault(reader: HDF5Reader, attrs: Any, where: str) -> dict[str, Any] | None:
    """The demo's ``fault`` attribute (a JSON object with a string ``kind``), or ``None``."""
    text = reader.attr(attrs, "fault", str, where, default=None)
    if text is None:
        return None
    try:
        fault = json.loads(text)
    except (ValueError, RecursionError) as err:
        reader.fail(where, f"attribute 'fault' is not valid JSON ({err})")
    reader.check(
        isinstance(fault, dict) and isinstance(fault.get("kind"), str),
        "attribute 'fault' must be a JSON object with a string \"kind\"",
        where,
    )
    return fault  # type: ignore[no-any-return]


def _read_optional_frames(
    reader: HDF5Reader, where: str, group: Any, n: int, images: NDArray[np.uint8] | None
) -> dict[str, NDArray[Any]]:
    """The depth and wrist datasets of one demo's ``obs`` group, validated (absent ones left out)."""
    out: dict[str, NDArray[Any]] = {}
    size = None if images is None else tuple(images.shape[1:3])
    if DEPTH_KEY in group:
        depth = reader.member(group, DEPTH_KEY, "dataset")
        at = f"{where}/obs/{DEPTH_KEY}"
        reader.check(
            depth.ndim == 3 and depth.shape[0] == n and depth.dtype in _DEPTH_DTYPES,
            f"must be float16 or float32 ({n}, H, W), actual: {depth.shape} {depth.dtype}",
            at,
        )
        reader.check(
            size is None or tuple(depth.shape[1:]) == size,
            f"must match the policy image size {size}, actual: {tuple(depth.shape[1:])}",
            at,
        )
        values = reader.read(depth, at)
        reader.check(
            bool(np.all(np.isfinite(values)) and np.all(values > 0)),
            "must hold finite positive distances (metres)",
            at,
        )
        out[DEPTH_KEY] = values
    if WRIST_KEY in group:
        wrist = reader.member(group, WRIST_KEY, "dataset")
        at = f"{where}/obs/{WRIST_KEY}"
        reader.check(
            wrist.ndim == 4 and wrist.shape[0] == n and wrist.shape[3] == 3 and wrist.dtype == np.uint8,
            f"must be uint8 ({n}, H, W, 3), actual: {wrist.shape} {wrist.dtype}",
            at,
        )
        reader.check(
            size is None or tuple(wrist.shape[1:3]) == size,
            f"must match the policy image size {size}, actual: {tuple(wrist.shape[1:3])}",
            at,
        )
        out[WRIST_KEY] = reader.read(wrist, at)
    return out


def _demo_order(name: str) -> int:
    suffix = name.split("_")[-1]
    return int(suffix) if suffix.isdigit() and len(suffix) <= 9 else -1


def read_demos(path: str | os.PathLike[str]) -> DemoFile:
    """Read and validate a demonstration file.

    The work is bounded (see :mod:`spr_reference.demos.hdf5_checks`): a corrupt header is refused
    before h5py opens the file and no dataset is read before its shape is checked.

    Raises:
        DemoFileError: the file is missing, unreadable (e.g. truncated), of another format, or
            inconsistent (wrong shapes or types, NaN values, a bool attribute that is not one);
            the message names the file and the HDF5 path of the problem.
    """
    h5py = _h5py()
    if not Path(path).is_file():
        raise DemoFileError(path, "", "no such file" if not Path(path).exists() else "not a file")
    fail = _failer(path)
    try:
        check_superblock(path, fail)
    except OSError as err:
        raise DemoFileError(path, "", f"cannot read the file ({err.strerror})") from None
    try:
        handle = h5py.File(path, "r")
    except H5_READ_ERRORS as err:
        raise DemoFileError(path, "", f"not a readable HDF5 file ({err})") from None
    reader = HDF5Reader(fail, h5py, DemoFileError)
    with reader.at("/"), handle:
        return _read_file(reader, path, handle)


def _read_file(reader: HDF5Reader, path: str | os.PathLike[str], handle: Any) -> DemoFile:
    reader.check("data" in handle, "missing group '/data' (not an spr-demos file)")
    data = reader.member(handle, "data", "group")
    attrs = data.attrs
    with reader.at("/data"):
        fmt = reader.attr(attrs, "format", str, "/data", default=None)
        reader.check(fmt == FORMAT, f"format must be {FORMAT!r}, actual value: {fmt!r:.60}")
        version = reader.attr(attrs, "format_version", int, "/data", default=-1)
        reader.check(
            version == FORMAT_VERSION, f"format_version must be {FORMAT_VERSION}, actual value: {version}"
        )
        try:
            env_args = json.loads(reader.attr(attrs, "env_args", str, "/data", default="{}"))
        except (ValueError, RecursionError) as err:
            reader.fail("/data", f"env_args is not valid JSON ({err})")
        reader.check(isinstance(env_args, dict), "env_args must be a JSON object")
        task = reader.attr(attrs, "task", str, "/data", default="")
        instruction = reader.attr(attrs, "instruction", str, "/data", default="")
        total = reader.attr(attrs, "total", int, "/data", default=-1)
    groups: dict[str, tuple[Demo, ...]] = {}
    for top in ("data", "failed"):
        if top not in handle:
            groups[top] = ()
            continue
        with reader.at(f"/{top}"):
            members = reader.member(handle, top, "group")
            names = sorted(members, key=_demo_order)
        demos = []
        for name in names:
            where = f"/{top}/{name}"
            reader.check(
                name.startswith("demo_") and name[5:].isdigit(),
                "unexpected member (only demo_<i> groups are allowed)",
                where,
            )
            with reader.at(where):
                demos.append(_read_demo(reader, where, reader.member(members, name, "group")))
        groups[top] = tuple(demos)
    reader.check(
        total == len(groups["data"]),
        f"attribute total is {total} but the file holds {len(groups['data'])} demos",
        "/data",
    )
    return DemoFile(
        path=str(path),
        task=task,
        instruction=instruction,
        env_args=env_args,
        demos=groups["data"],
        failed=groups["failed"],
    )
