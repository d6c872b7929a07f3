"""LIBERO's released demonstrations (``<suite>/<task>_demo.hdf5``), streamed one demo at a time.

The layout is what LIBERO's ``scripts/create_dataset.py`` writes (file and line of each key in
``docs/curation.md``)::

    data                 attrs: env_name, problem_info (JSON: language_instruction, ...),
                                macros_image_convention ("opengl"), bddl_file_name,
                                bddl_file_content, env_args (JSON), num_demos, total
    data/demo_<i>        attrs: num_samples, model_file (scene XML), init_state
        actions (T, 7), states (T, 1 + nq + nv), robot_states (T, 9), rewards (T,), dones (T,)
        obs/agentview_rgb, obs/eye_in_hand_rgb (T, 128, 128, 3) uint8, upside down (OpenGL)
        obs/ee_pos (T, 3), obs/ee_ori (T, 3), obs/ee_states (T, 6), obs/gripper_states (T, 2),
        obs/joint_states (T, 7)

**Alignment.** ``states[k]`` is the state *before* ``actions[k]`` but every ``obs`` entry is
recorded *after* it (the script steps, then appends the observation), and the first 5 steps are
already dropped. The frame an action is taken from is therefore ``obs[k - 1]`` for
``actions[k]``: an episode pairs ``obs[0 .. T-2]`` with ``actions[1 .. T-1]`` (``T - 1`` frames;
the state before ``actions[0]`` has no image). Gripper ``-1`` open, ``+1`` close.

The task comes from ``bddl_file_name`` (``.../bddl_files/<suite>/<task>.bddl``), the goals from
``bddl_file_content``, the camera from the harness's rebuild of that scene
(:class:`~spr_reference.curation.sources.scene.LiberoScenes`). Frames are turned into the
harness orientation; the grip track is ``obs/ee_pos`` through the camera.

Example:
    >>> source = LiberoHdf5Source("libero_spatial/")  # doctest: +SKIP
    >>> episode = source.load(source.demos()[0])  # doctest: +SKIP
"""

from __future__ import annotations

import abc
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from progress_monitor import install_hint
from spr_reference.curation.episode import DemoEpisode, TaskStructure
from spr_reference.curation.hdf5 import task_structure_from_bddl
from spr_reference.curation.sources.base import DemoRef, SourceError, to_policy_frames
from spr_reference.curation.sources.scene import LIBERO_SUITES, LiberoScenes, Scenes

__all__ = ["FileInfo", "Hdf5DemoSource", "LiberoHdf5Source", "demo_files"]

_DEMO: Final = re.compile(r"^demo_(\d+)$")
_CONVENTIONS: Final = {"opengl": "opengl", "opencv": "upright"}


def demo_files(path: str | os.PathLike[str]) -> list[Path]:
    """The HDF5 files of ``path``: the file itself, or every ``*.hdf5`` below a folder, sorted.

    Raises:
        SourceError: nothing to read there.
    """
    root = Path(path)
    if root.is_file():
        return [root]
    if not root.is_dir():
        raise SourceError(str(root), "no such file or folder")
    files = sorted(p for p in root.rglob("*.hdf5") if p.is_file())
    if not files:
        raise SourceError(str(root), "the folder holds no .hdf5 file")
    return files


def _h5py() -> Any:
    try:
        import h5py
    except ImportError:
        raise ImportError(f"reading LIBERO HDF5 needs h5py: {install_hint('data')}") from None
    return h5py


@dataclass(frozen=True, slots=True)
class FileInfo:
    """What one HDF5 file says about all its demos."""

    instruction: str
    task: str | None
    suite: str | None
    structure: TaskStructure | None
    orientation: str


class Hdf5DemoSource(abc.ABC):
    """Common reader of LIBERO-layout HDF5 files (one task a file); subclasses read the file-level
    facts (:meth:`file_info`) and say whether ``obs[k]`` follows ``actions[k]`` (``obs_after``).

    Args:
        path: one file, or a folder (every ``*.hdf5`` below it, sorted).
        scenes: task lookups and cameras (default: the installed LIBERO and the harness).
        wrist: also read ``obs/eye_in_hand_rgb``.
        suites: the LIBERO suites a task may come from (default: all, in ``LIBERO_SUITES`` order).
    """

    kind: str = "hdf5"
    obs_after: bool = False

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        scenes: Scenes | None = None,
        wrist: bool = True,
        suites: tuple[str, ...] | None = None,
    ) -> None:
        self.path = Path(path)
        self.files = demo_files(path)
        self.scenes: Scenes = scenes if scenes is not None else LiberoScenes()
        self.wrist = wrist
        self.suites = suites
        self._info: dict[Path, FileInfo] = {}

    @abc.abstractmethod
    def file_info(self, file: Path, data: Any) -> FileInfo:
        """The file-level facts of ``file`` (its ``data`` group is open); every subclass reads them."""

    def settings(self) -> dict[str, Any]:
        """JSON-ready description of the source."""
        return {"format": self.kind, "path": str(self.path.resolve()), "wrist": self.wrist}

    def _open(self, file: Path) -> Any:
        try:
            return _h5py().File(file, "r")
        except OSError as err:
            raise SourceError(str(file), f"not a readable HDF5 file ({err})") from None

    def demos(self) -> tuple[DemoRef, ...]:
        """Every demo of every file, files in order, demos by their number (gaps allowed)."""
        out = []
        for file in self.files:
            with self._open(file) as fh:
                if "data" not in fh:
                    raise SourceError(str(file), "missing group 'data'")
                info = self._info.setdefault(file, self.file_info(file, fh["data"]))
                numbered = sorted(
                    (int(m.group(1)), key) for key in fh["data"] if (m := _DEMO.match(key)) is not None
                )
            prefix = "" if len(self.files) == 1 else f"{file.stem}/"
            for _, key in numbered:
                where = {"file": str(file), "group": key}
                out.append(DemoRef(prefix + key, info.instruction, info.task, info.suite, where))
        return tuple(out)

    def _group(self, fh: Any, ref: DemoRef) -> Any:
        group = fh["data"].get(ref.where["group"])
        if group is None:
            raise SourceError(
                ref.where["file"], f"missing group 'data/{ref.where['group']}'", demo=ref.demo_id
            )
        return group

    def _read(self, group: Any, key: str, ref: DemoRef, width: int | None = None) -> NDArray[Any]:
        if key not in group:
            raise SourceError(ref.where["file"], f"missing dataset '{group.name}/{key}'", demo=ref.demo_id)
        value = np.asarray(group[key][()])
        if width is not None and (value.ndim != 2 or value.shape[1] != width):
            raise SourceError(
                ref.where["file"],
                f"'{group.name}/{key}' must have shape (T, {width}), actual shape: {value.shape}",
                demo=ref.demo_id,
            )
        return value

    def actions(self, ref: DemoRef) -> NDArray[np.float64]:
        """The aligned ``(T', 7)`` actions of one demo (no images read)."""
        with self._open(Path(ref.where["file"])) as fh:
            actions = self._read(self._group(fh, ref), "actions", ref, 7).astype(np.float64)
        return actions[1:] if self.obs_after else actions

    def load(self, ref: DemoRef) -> DemoEpisode:
        """One demo as an aligned episode in the harness orientation (see the module docstring)."""
        file = Path(ref.where["file"])
        with self._open(file) as fh:
            info = self._info.setdefault(file, self.file_info(file, fh["data"]))
            group = self._group(fh, ref)
            actions = self._read(group, "actions", ref, 7).astype(np.float64)
            obs = group.get("obs")
            if obs is None:
                raise SourceError(str(file), f"missing group '{group.name}/obs'", demo=ref.demo_id)
            frames = self._read(obs, "agentview_rgb", ref)
            positions = self._read(obs, "ee_pos", ref, 3).astype(np.float64)
            fingers = (
                self._read(obs, "gripper_states", ref, 2).astype(np.float64)
                if "gripper_states" in obs
                else None
            )
            wrist = (
                self._read(obs, "eye_in_hand_rgb", ref) if self.wrist and "eye_in_hand_rgb" in obs else None
            )
        if frames.ndim != 4 or frames.shape[3] != 3 or frames.dtype != np.uint8:
            raise SourceError(
                str(file),
                f"'obs/agentview_rgb' must be a (T, H, W, 3) uint8 array, "
                f"actual: {frames.shape} {frames.dtype}",
                demo=ref.demo_id,
            )
        n = len(actions)
        for name, value in (("agentview_rgb", frames), ("ee_pos", positions), ("gripper_states", fingers)):
            if value is not None and len(value) != n:
                raise SourceError(
                    str(file), f"'obs/{name}' has {len(value)} rows but 'actions' has {n}", demo=ref.demo_id
                )
        if self.obs_after:  # obs[k] shows the result of actions[k]: pair it with actions[k + 1]
            if n < 2:
                raise SourceError(str(file), f"needs at least 2 steps, actual: {n}", demo=ref.demo_id)
            actions = actions[1:]
            frames, positions = frames[:-1], positions[:-1]
            fingers = None if fingers is None else fingers[:-1]
            wrist = None if wrist is None else wrist[:-1]
        if info.task is None:
            raise SourceError(
                str(file),
                "no task of the installed LIBERO benchmark matches this file, so its agentview camera "
                "cannot be rebuilt",
                demo=ref.demo_id,
            )
        height, width = frames.shape[1:3]
        return DemoEpisode(
            demo_id=ref.demo_id,
            instruction=info.instruction,
            actions=actions,
            frames=to_policy_frames(frames, info.orientation),
            grip_positions=positions,
            camera=self.scenes.camera(info.task, int(width), int(height)),
            task=info.structure,
            meta={
                "source": str(file),
                "format": self.kind,
                "demo": ref.where["group"],
                "task": info.task,
                "suite": info.suite,
            },
            wrist_frames=None if wrist is None else to_policy_frames(wrist, info.orientation),
            gripper_width=None if fingers is None else fingers[:, 0] - fingers[:, 1],
        )


class LiberoHdf5Source(Hdf5DemoSource):
    """LIBERO's released HDF5 (see the module docstring): obs recorded after each action.

    Example:
        >>> LiberoHdf5Source.obs_after
        True
    """

    kind = "libero"
    obs_after = True

    def file_info(self, file: Path, data: Any) -> FileInfo:
        """Instruction, task, goals and orientation from the ``data`` attributes."""
        attrs = data.attrs
        for key in ("problem_info", "bddl_file_name"):
            if key not in attrs:
                raise SourceError(str(file), f"missing attribute 'data.{key}' (not a LIBERO demo file)")
        try:
            problem = json.loads(_text(attrs["problem_info"]))
            instruction = str(problem["language_instruction"])
        except (ValueError, KeyError, TypeError):
            raise SourceError(
                str(file), "attribute 'data.problem_info' must be JSON with a 'language_instruction'"
            ) from None
        bddl = Path(_text(attrs["bddl_file_name"]))
        suite = bddl.parent.name
        known = (suite,) if suite in LIBERO_SUITES else self.suites
        task = self.scenes.task_by_name(bddl.stem, known)
        content = _text(attrs["bddl_file_content"]) if "bddl_file_content" in attrs else None
        structure = task_structure_from_bddl(content) if content else None
        if structure is None and task is not None:
            structure = self.scenes.structure(task)
        convention = _text(attrs.get("macros_image_convention", "opengl"))
        if convention not in _CONVENTIONS:
            raise SourceError(
                str(file),
                f"attribute 'data.macros_image_convention' must be one of {sorted(_CONVENTIONS)}, "
                f"actual value: {convention!r}",
            )
        return FileInfo(
            instruction, task, task.split("/")[0] if task else suite, structure, _CONVENTIONS[convention]
        )


def _text(value: Any) -> str:
    return value.decode("utf-8") if isinstance(value, bytes) else str(value)
