"""Demonstration recording to ``spr-demos`` HDF5: a runner hook collecting one episode
(:class:`DemoRecorder`) and an atomic file writer (:class:`DemoWriter`).

The file layout, the types a file reads into and the validating reader (:func:`read_demos`) are
in :mod:`spr_reference.demos.format`; they are re-exported here, so
``from spr_reference.demos.recording import read_demos`` keeps working.

Files are written to a temporary name in the same folder and moved into place at the end, so a
crash never leaves a half-written file under the final name.

Example:
    >>> recorder = DemoRecorder(image_size=128)  # doctest: +SKIP
    >>> result = run_episode(env, ScriptedExpert(env), render=False, hooks=[recorder])  # doctest: +SKIP
    >>> writer = DemoWriter("demos.hdf5", task="lift", instruction="lift the cube", env_args={})
    >>> with writer:  # doctest: +SKIP
    ...     writer.add(*recorder.arrays(), success=result.success, init_state=0, instruction="lift the cube")
    '/data/demo_0'
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from progress_monitor.atomic import atomic_path
from spr_reference.demos.format import (
    _FRAME_KEYS,
    _OBS_WIDTHS,
    DEPTH_KEY,
    FORMAT,
    FORMAT_VERSION,
    IMAGE_KEY,
    WRIST_CAMERA,
    WRIST_KEY,
    Demo,
    DemoFile,
    DemoFileError,
    _h5py,
    read_demos,
)
from spr_reference.sim.camera import IMAGE_ORIENTATION, render_with_depth

if TYPE_CHECKING:
    from spr_reference.sim.env import Observation, SimEnv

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
    "DemoRecorder",
    "DemoWriter",
    "read_demos",
]


@dataclass
class DemoRecorder:
    """A runner hook collecting one episode: pass it in ``run_episode(..., hooks=[recorder])``.

    Args:
        image_size: also record the policy image at this size each step (0: no images).
        depth: also record the policy camera's metric depth (float16 metres), rendered in the same
            call as the image; needs ``image_size``.
        wrist: also record the wrist camera (``robot0_eye_in_hand``) at ``image_size``.
    """

    image_size: int = 0
    depth: bool = False
    wrist: bool = False
    states: list[NDArray[np.float64]] = field(default_factory=list)
    actions: list[NDArray[np.float64]] = field(default_factory=list)
    obs: dict[str, list[NDArray[Any]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.image_size < 0:
            raise ValueError(f"image_size must be >= 0, actual value: {self.image_size}")
        for name in ("depth", "wrist"):
            if getattr(self, name) and not self.image_size:
                raise ValueError(f"{name}=True needs image_size > 0, actual value: {self.image_size}")

    def __call__(self, env: SimEnv, observation: Observation, action: NDArray[np.float64] | None) -> None:
        if action is None:
            self.states.clear()
            self.actions.clear()
            self.obs = {key: [] for key in (*_OBS_WIDTHS, *_FRAME_KEYS)}
        else:
            self.actions.append(np.asarray(action, dtype=np.float64))
        # Store the state/observation *before* the next action; the runner calls after the reset
        # and after each step, so the last entry is trimmed when the demo is finished.
        self.states.append(env.get_state())
        grid = observation.grip_pixel.grid
        values = {
            "eef_pos": observation.eef_pos,
            "eef_quat": observation.eef_quat,
            "gripper_qpos": observation.gripper_qpos,
            "joint_pos": observation.joint_pos,
            "grip_pixel": np.array([-1, -1] if grid is None else [grid.x, grid.y], dtype=np.int16),
        }
        for key, value in values.items():
            self.obs[key].append(np.asarray(value))
        if self.depth:
            image, depth = render_with_depth(env, size=self.image_size)
            self.obs[IMAGE_KEY].append(image)
            self.obs[DEPTH_KEY].append(depth.astype(np.float16))
        elif self.image_size:
            self.obs[IMAGE_KEY].append(env.render(size=self.image_size))
        if self.wrist:
            self.obs[WRIST_KEY].append(env.render(WRIST_CAMERA, size=self.image_size))

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[str, NDArray[Any]]]:
        """``states``, ``actions`` and ``obs`` arrays aligned on the N executed actions."""
        n = len(self.actions)
        states = np.stack(self.states[:n]) if n else np.zeros((0, 0))
        actions = np.stack(self.actions) if n else np.zeros((0, 7))
        obs = {key: np.stack(vals[:n]) for key, vals in self.obs.items() if vals and n}
        return states, actions, obs


class DemoWriter:
    """Write demonstrations to ``path`` atomically (temporary file, then ``os.replace``).

    Use as a context manager; on an exception the temporary file is removed and ``path`` is left
    untouched.

    Args:
        path: destination file.
        task: task name.
        instruction: the task instruction.
        env_args: task and env settings (``SimEnv.settings()``).
    """

    def __init__(
        self, path: str | os.PathLike[str], *, task: str, instruction: str, env_args: dict[str, Any]
    ) -> None:
        self.path = Path(path)
        self._written = contextlib.ExitStack()  # holds the atomic_path of the file being written
        self._task = task
        self._instruction = instruction
        self._env_args = env_args
        self._file: Any = None
        self._counts = {"data": 0, "failed": 0}

    def __enter__(self) -> DemoWriter:
        h5py = _h5py()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self._written.enter_context(atomic_path(self.path))
        try:
            self._file = h5py.File(tmp, "w")
        except BaseException:
            self._written.close()
            raise
        data = self._file.create_group("data")
        data.attrs.update(
            {
                "format": FORMAT,
                "format_version": FORMAT_VERSION,
                "task": self._task,
                "instruction": self._instruction,
                "env_args": json.dumps(self._env_args, sort_keys=True),
                "image_orientation": IMAGE_ORIENTATION,
                "total": 0,
            }
        )
        return self

    @property
    def num_demos(self) -> int:
        """Successful (or kept) demos written to ``/data`` so far."""
        return self._counts["data"]

    def add(
        self,
        states: NDArray[np.float64],
        actions: NDArray[np.float64],
        obs: dict[str, NDArray[Any]],
        *,
        success: bool,
        init_state: int,
        instruction: str,
        group: str = "data",
        init_seed: int | None = None,
        fault: dict[str, Any] | None = None,
    ) -> str:
        """Append one demo to ``group`` (``"data"`` or ``"failed"``); returns its HDF5 path.

        ``init_state`` is the fixed initial state's index, or -1 for a fresh state drawn with
        :meth:`~spr_reference.sim.env.SimEnv.sample_init_state` from ``init_seed``. ``fault``
        (JSON-ready, with a ``kind``; layout in :mod:`spr_reference.demos.format`) describes the
        fault injected in the episode; without one the demo has no ``fault`` attribute.
        """
        if self._file is None:
            raise RuntimeError("DemoWriter.add() called outside its 'with' block")
        if group not in self._counts:
            raise ValueError(f"group must be 'data' or 'failed', actual value: {group!r}")
        if fault is not None and not isinstance(fault.get("kind"), str):
            raise ValueError(f"fault must have a string 'kind', actual value: {fault!r:.80}")
        fault_text = None if fault is None else json.dumps(fault, sort_keys=True)
        parent = self._file.require_group(group)
        name = f"demo_{self._counts[group]}"
        self._counts[group] += 1
        demo = parent.create_group(name)
        n = int(actions.shape[0])
        demo.attrs.update(
            {
                "num_samples": n,
                "success": bool(success),
                "init_state": int(init_state),
                "instruction": instruction,
            }
        )
        if init_seed is not None:
            demo.attrs["init_seed"] = int(init_seed)
        if fault is not None:
            demo.attrs["fault"] = fault_text
        demo.create_dataset("states", data=np.asarray(states, dtype=np.float64), compression="gzip")
        demo.create_dataset("actions", data=np.asarray(actions, dtype=np.float64))
        dones = np.zeros(n, dtype=np.uint8)
        if success and n:
            dones[-1] = 1
        demo.create_dataset("dones", data=dones)
        group_obs = demo.create_group("obs")
        for key, value in obs.items():
            options = (
                {"compression": "gzip", "chunks": (1, *value.shape[1:])} if key in _FRAME_KEYS and n else {}
            )
            group_obs.create_dataset(key, data=value, **options)
        if group == "data":
            self._file["data"].attrs["total"] = self._counts["data"]
        return f"/{group}/{name}"

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        file, self._file = self._file, None
        try:
            if file is not None:
                file.close()
        except BaseException:
            self._written.__exit__(*sys.exc_info())  # removes the temporary file
            raise
        self._written.__exit__(exc_type, exc, tb)  # moves it into place, or (on an exception) removes it
