"""LeRobot datasets, format v2.0/v2.1 and v3.0, read with pyarrow and ffmpeg (no lerobot install).

- **v2.x**: ``meta/info.json`` (``codebase_version``, ``fps``, ``features``, ``chunks_size``,
  ``data_path``, ``video_path``), ``meta/episodes.jsonl`` (``episode_index``, ``tasks``,
  ``length``), ``meta/tasks.jsonl``; one ``data/chunk-000/episode_000000.parquet`` and one
  ``videos/chunk-000/<key>/episode_000000.mp4`` per episode (numbers zero-padded to 3 and 6 digits).
- **v3.0**: episodes packed in ``data/chunk-000/file-000.parquet`` and
  ``videos/<key>/chunk-000/file-000.mp4``, located through ``meta/episodes/*/*.parquet``
  (``data/chunk_index``, ``data/file_index``, ``videos/<key>/chunk_index``, ``file_index``,
  ``from_timestamp``), tasks in ``meta/tasks.parquet``.

A camera feature is ``"video"`` (decoded from the mp4, from the episode's first timestamp) or
``"image"`` (PNG bytes in the parquet, as ``physical-intelligence/libero`` stores them). Keys
are found by name unless given: the policy image ``observation.images.image`` or ``image``, the
wrist ``...wrist_image``, the state ``observation.state`` or ``state``, the action ``action`` or
``actions``. Frame ``k`` pairs with action ``k`` (LeRobot records observation and action of a
step together). The grip track is ``state[:3]`` (LIBERO's end-effector position) through the
agentview camera of the LIBERO task whose instruction the episode carries; with an 8-D LIBERO
state, ``state[6] - state[7]`` is the finger gap. Images are ``"rot180"`` (LeRobot's LIBERO
conversions) unless ``orientation`` says otherwise.

Example:
    >>> source = LeRobotSource("physical-intelligence/libero")  # doctest: +SKIP
    >>> source.version, len(source.demos())  # doctest: +SKIP
    ('v2.0', 1693)
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from progress_monitor import install_hint
from spr_reference.curation.episode import DemoEpisode
from spr_reference.curation.sources.base import DemoRef, SourceError, _check_orientation, to_policy_frames
from spr_reference.curation.sources.scene import LiberoScenes, Scenes
from spr_reference.curation.sources.video import decode_frames

__all__ = ["LeRobotSource"]

_IMAGE_KEYS: Final = ("observation.images.image", "image", "observation.images.agentview", "agentview_image")
_WRIST_KEYS: Final = ("observation.images.wrist_image", "wrist_image", "observation.images.wrist")
_STATE_KEYS: Final = ("observation.state", "state")
_ACTION_KEYS: Final = ("action", "actions")


def _pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ImportError(f"reading LeRobot datasets needs pyarrow: {install_hint('data')}") from None
    return pa, pq


def _jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        raise SourceError(str(path), "no such file")
    out = []
    with open(path, encoding="utf-8") as fh:
        for number, line in enumerate(fh, 1):
            if line.strip():
                try:
                    out.append(json.loads(line))
                except json.JSONDecodeError as err:
                    raise SourceError(f"{path}:{number}", f"not valid JSON ({err.msg})") from None
    return out


class LeRobotSource:
    """A LeRobot dataset folder (see the module docstring).

    Args:
        root: the dataset folder (holding ``meta/info.json``).
        image_key, wrist_key, state_key, action_key: feature names (default: found by name).
        orientation: how the images are stored (``"rot180"``, ``"opengl"`` or ``"upright"``).
        wrist: also read the wrist camera.
        scenes: task lookups and cameras (default: the installed LIBERO and the harness).
        suites: the LIBERO suites an instruction is looked up in (default: all, in order).
    """

    kind = "lerobot"

    def __init__(
        self,
        root: str | os.PathLike[str],
        *,
        image_key: str | None = None,
        wrist_key: str | None = None,
        state_key: str | None = None,
        action_key: str | None = None,
        orientation: str = "rot180",
        wrist: bool = True,
        scenes: Scenes | None = None,
        suites: tuple[str, ...] | None = None,
    ) -> None:
        _check_orientation(orientation)
        self.root = Path(root)
        info_path = self.root / "meta" / "info.json"
        if not info_path.is_file():
            raise SourceError(str(self.root), "no meta/info.json: not a LeRobot dataset folder")
        try:
            self.info: dict[str, Any] = json.loads(info_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as err:
            raise SourceError(str(info_path), f"not valid JSON ({err.msg})") from None
        self.version = str(self.info.get("codebase_version", ""))
        if not self.version.startswith(("v2.", "v3.")):
            raise SourceError(
                str(info_path), f"codebase_version must be v2.x or v3.0, actual value: {self.version!r}"
            )
        self.features: dict[str, Any] = self.info.get("features", {})
        self.fps = float(self.info.get("fps", 0)) or 1.0
        self.image_key = self._key(image_key, _IMAGE_KEYS, "image", camera=True)
        wanted_wrist = wrist_key if wrist_key is not None or not wrist else self._find(_WRIST_KEYS)
        self.wrist_key = self._key(wanted_wrist, (), "wrist", camera=True) if wanted_wrist else None
        self.state_key = self._key(state_key, _STATE_KEYS, "state")
        self.action_key = self._key(action_key, _ACTION_KEYS, "action")
        self.orientation = orientation
        self.scenes: Scenes = scenes if scenes is not None else LiberoScenes()
        self.suites = suites
        self._tasks: dict[str, str | None] = {}

    def _find(self, names: tuple[str, ...]) -> str | None:
        return next((n for n in names if n in self.features), None)

    def _key(self, given: str | None, names: tuple[str, ...], what: str, camera: bool = False) -> str:
        key = given if given is not None else self._find(names)
        if key is None or key not in self.features:
            raise SourceError(
                str(self.root / "meta" / "info.json"),
                f"no {what} feature {given or ' or '.join(names)!r}; features: {sorted(self.features)}",
            )
        dtype = self.features[key].get("dtype")
        if camera and dtype not in ("video", "image"):
            raise SourceError(
                str(self.root / "meta" / "info.json"),
                f"feature {key!r} must have dtype 'video' or 'image', actual: {dtype!r}",
            )
        return key

    def settings(self) -> dict[str, Any]:
        """JSON-ready description of the source."""
        return {
            "format": self.kind,
            "path": str(self.root.resolve()),
            "version": self.version,
            "keys": [self.image_key, self.wrist_key, self.state_key, self.action_key],
            "orientation": self.orientation,
        }

    # -- listing --------------------------------------------------------------------------

    def _episode_rows(self) -> list[dict[str, Any]]:
        if self.version.startswith("v2."):
            return _jsonl(self.root / "meta" / "episodes.jsonl")
        _, pq = _pyarrow()
        files = sorted((self.root / "meta" / "episodes").rglob("*.parquet"))
        if not files:
            raise SourceError(str(self.root / "meta" / "episodes"), "holds no episode parquet file")
        wanted = ["episode_index", "tasks", "length", "data/chunk_index", "data/file_index"]
        for key in (self.image_key, self.wrist_key):
            if key is not None and self.features[key]["dtype"] == "video":
                wanted += [
                    f"videos/{key}/chunk_index",
                    f"videos/{key}/file_index",
                    f"videos/{key}/from_timestamp",
                ]
        rows: list[dict[str, Any]] = []
        for file in files:
            table = pq.read_table(file)
            missing = [c for c in wanted if c not in table.column_names]
            if missing:
                raise SourceError(str(file), f"missing columns {missing}")
            rows += table.select(wanted).to_pylist()
        return rows

    def _task(self, instruction: str) -> str | None:
        if instruction not in self._tasks:
            self._tasks[instruction] = self.scenes.task_by_instruction(instruction, self.suites)
        return self._tasks[instruction]

    def demos(self) -> tuple[DemoRef, ...]:
        """Every episode, by episode index."""
        out = []
        for row in sorted(self._episode_rows(), key=lambda r: int(r["episode_index"])):
            tasks = row.get("tasks") or []
            if not tasks:
                raise SourceError(str(self.root / "meta"), f"episode {row['episode_index']} lists no task")
            instruction = str(tasks[0])
            task = self._task(instruction)
            suite = task.split("/")[0] if task else None
            out.append(
                DemoRef(f"episode_{int(row['episode_index']):06d}", instruction, task, suite, dict(row))
            )
        return tuple(out)

    # -- loading ----------------------------------------------------------------------------

    def _data_file(self, row: dict[str, Any]) -> Path:
        episode = int(row["episode_index"])
        template = str(self.info.get("data_path", ""))
        if self.version.startswith("v2."):
            chunk = episode // int(self.info.get("chunks_size", 1000))
            return self.root / template.format(episode_chunk=chunk, episode_index=episode)
        return self.root / template.format(
            chunk_index=row["data/chunk_index"], file_index=row["data/file_index"]
        )

    def _video(self, row: dict[str, Any], key: str) -> tuple[Path, float]:
        episode = int(row["episode_index"])
        template = str(self.info.get("video_path") or "")
        if self.version.startswith("v2."):
            chunk = episode // int(self.info.get("chunks_size", 1000))
            return self.root / template.format(episode_chunk=chunk, video_key=key, episode_index=episode), 0.0
        path = template.format(
            video_key=key,
            chunk_index=row[f"videos/{key}/chunk_index"],
            file_index=row[f"videos/{key}/file_index"],
        )
        return self.root / path, float(row[f"videos/{key}/from_timestamp"])

    def _table(self, ref: DemoRef, columns: list[str]) -> dict[str, Any]:
        _, pq = _pyarrow()
        path = self._data_file(ref.where)
        if not path.is_file():
            raise SourceError(str(path), "no such data file", demo=ref.demo_id)
        names = pq.read_schema(path).names
        missing = [c for c in columns if c not in names]
        if missing:
            raise SourceError(str(path), f"missing columns {missing}", demo=ref.demo_id)
        episode = int(ref.where["episode_index"])
        table = pq.read_table(path, columns=columns, filters=[("episode_index", "=", episode)])
        data = table.sort_by("frame_index").to_pydict()
        if not data["frame_index"]:
            raise SourceError(str(path), f"holds no row of episode {episode}", demo=ref.demo_id)
        return dict(data)

    def actions(self, ref: DemoRef) -> NDArray[np.float64]:
        """The ``(T, 7)`` actions of one episode (no images read)."""
        data = self._table(ref, ["episode_index", "frame_index", self.action_key])
        return self._matrix(data, self.action_key, ref, 7)

    def _matrix(self, data: dict[str, Any], key: str, ref: DemoRef, width: int | None) -> NDArray[np.float64]:
        try:
            value = np.asarray(data[key], dtype=np.float64)
        except (TypeError, ValueError):
            raise SourceError(str(self.root), f"column {key!r} is not numeric", demo=ref.demo_id) from None
        if value.ndim != 2 or (width is not None and value.shape[1] != width):
            raise SourceError(
                str(self.root),
                f"column {key!r} must have shape (T, {width or 'D'}), actual shape: {value.shape}",
                demo=ref.demo_id,
            )
        return value

    def _frames(self, ref: DemoRef, key: str, data: dict[str, Any], n: int) -> NDArray[np.uint8]:
        if self.features[key]["dtype"] == "image":
            from PIL import Image

            images = [np.asarray(Image.open(io.BytesIO(cell["bytes"])).convert("RGB")) for cell in data[key]]
            frames = np.stack(images)
        else:
            path, start = self._video(ref.where, key)
            frames = decode_frames(path, start + float(data["timestamp"][0]), n, self.fps, self._size(key))
        return to_policy_frames(frames, self.orientation)

    def _size(self, key: str) -> tuple[int, int]:
        """``(height, width)`` of a camera feature (``shape`` is HWC, or CHW when ``names`` say so)."""
        feature = self.features[key]
        shape = [int(v) for v in feature.get("shape", ())]
        names = [str(n).lower() for n in feature.get("names") or []]
        if len(shape) != 3:
            raise SourceError(str(self.root / "meta" / "info.json"), f"feature {key!r} needs a 3-D shape")
        return (shape[1], shape[2]) if names[:1] and names[0].startswith("channel") else (shape[0], shape[1])

    def load(self, ref: DemoRef) -> DemoEpisode:
        """One episode in the harness orientation (see the module docstring)."""
        columns = ["episode_index", "frame_index", "timestamp", self.state_key, self.action_key]
        cameras = [k for k in (self.image_key, self.wrist_key) if k is not None]
        columns += [k for k in cameras if self.features[k]["dtype"] == "image"]
        data = self._table(ref, columns)
        actions = self._matrix(data, self.action_key, ref, 7)
        state = self._matrix(data, self.state_key, ref, None)
        n = len(actions)
        stamps = np.asarray(data["timestamp"], dtype=np.float64)
        expected = stamps[0] + np.arange(n) / self.fps
        if np.abs(stamps - expected).max() > 0.25 / self.fps:
            frame = int(np.argmax(np.abs(stamps - expected) > 0.25 / self.fps))
            raise SourceError(
                str(self._data_file(ref.where)),
                f"timestamps are not spaced 1/fps ({self.fps:g} fps)",
                demo=ref.demo_id,
                frame=frame,
            )
        if state.shape[1] < 3:
            raise SourceError(
                str(self.root),
                f"state must hold the end-effector position, actual width: {state.shape[1]}",
                demo=ref.demo_id,
            )
        if ref.task is None:
            raise SourceError(
                str(self.root),
                f"no task of the installed LIBERO benchmark has the instruction {ref.instruction!r}, so its "
                "agentview camera cannot be rebuilt",
                demo=ref.demo_id,
            )
        frames = self._frames(ref, self.image_key, data, n)
        wrist = self._frames(ref, self.wrist_key, data, n) if self.wrist_key else None
        height, width = frames.shape[1:3]
        return DemoEpisode(
            demo_id=ref.demo_id,
            instruction=ref.instruction,
            actions=actions,
            frames=frames,
            grip_positions=state[:, :3],
            camera=self.scenes.camera(ref.task, int(width), int(height)),
            task=self.scenes.structure(ref.task),
            meta={
                "source": str(self.root),
                "format": f"lerobot-{self.version}",
                "demo": ref.demo_id,
                "task": ref.task,
                "suite": ref.suite,
            },
            wrist_frames=wrist,
            gripper_width=state[:, 6] - state[:, 7] if state.shape[1] == 8 else None,
        )
