"""Writers of the public dataset formats, key for key, for fixtures (tests and benchmarks).

Each mirrors its public writer; ``docs/curation.md`` cites the file and line of every key:

- :func:`write_libero_hdf5`: LIBERO ``scripts/create_dataset.py`` (attributes, per-demo groups,
  ``ee_states = hstack(ee_pos, axis-angle)``, rewards and dones 1 at the last step);
- :func:`write_nonoops_hdf5`: OpenVLA ``experiments/robot/libero/regenerate_libero_dataset.py``
  (no attributes, ``demo_<i>`` keeps the original number);
- :func:`write_lerobot_v21` / :func:`write_lerobot_v30`: LeRobot's v2.1 and v3.0 layouts
  (``meta/info.json`` as ``create_empty_dataset_info`` fills it, episodes and tasks metadata,
  parquet columns as ``datasets`` writes them, AV1 mp4 encoded as ``encode_video_frames`` does:
  ``libsvtav1``, ``yuv420p``, ``g=2``, ``crf=30``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass
class LiberoDemo:
    """One demo's arrays as LIBERO stores them (images in the OpenGL orientation)."""

    actions: NDArray[np.float64]
    states: NDArray[np.float64]
    robot_states: NDArray[np.float64]
    agentview: NDArray[np.uint8]
    eye_in_hand: NDArray[np.uint8]
    ee_pos: NDArray[np.float64]
    ee_ori: NDArray[np.float64]
    gripper_states: NDArray[np.float64]
    joint_states: NDArray[np.float64]
    model_file: str = "<mujoco/>"
    extras: dict[str, Any] = field(default_factory=dict)  # test-only side data (masks...), not written


def _obs(group: Any, demo: LiberoDemo) -> None:
    ee_states = np.hstack([demo.ee_pos, demo.ee_ori])
    obs = group.create_group("obs")
    obs.create_dataset("gripper_states", data=demo.gripper_states)
    obs.create_dataset("joint_states", data=demo.joint_states)
    obs.create_dataset("ee_states", data=ee_states)
    obs.create_dataset("ee_pos", data=ee_states[:, :3])
    obs.create_dataset("ee_ori", data=ee_states[:, 3:])
    obs.create_dataset("agentview_rgb", data=demo.agentview)
    obs.create_dataset("eye_in_hand_rgb", data=demo.eye_in_hand)


def _ends(n: int) -> NDArray[np.uint8]:
    out = np.zeros(n, dtype=np.uint8)
    out[-1] = 1
    return out


def write_libero_hdf5(
    path: str | os.PathLike[str],
    demos: list[LiberoDemo],
    *,
    instruction: str,
    bddl_file_name: str,
    bddl_content: str,
    problem_name: str,
    env_name: str = "Libero_Tabletop_Manipulation",
) -> None:
    """A file as LIBERO's ``create_dataset.py`` writes it (demos numbered 0..n-1)."""
    import h5py

    with h5py.File(path, "w") as fh:
        grp = fh.create_group("data")
        grp.attrs["env_name"] = env_name
        grp.attrs["problem_info"] = json.dumps(
            {"problem_name": problem_name, "domain_name": "robosuite", "language_instruction": instruction}
        )
        grp.attrs["macros_image_convention"] = "opengl"
        grp.attrs["bddl_file_name"] = bddl_file_name
        grp.attrs["bddl_file_content"] = bddl_content
        env_kwargs = {"bddl_file_name": bddl_file_name, "camera_heights": 128, "camera_widths": 128}
        grp.attrs["env_args"] = json.dumps(
            {
                "type": 1,
                "env_name": env_name,
                "problem_name": problem_name,
                "bddl_file": bddl_file_name,
                "env_kwargs": env_kwargs,
            }
        )
        total = 0
        for i, demo in enumerate(demos):
            ep = grp.create_group(f"demo_{i}")
            _obs(ep, demo)
            ep.create_dataset("actions", data=demo.actions)
            ep.create_dataset("states", data=demo.states)
            ep.create_dataset("robot_states", data=demo.robot_states)
            ep.create_dataset("rewards", data=_ends(len(demo.actions)))
            ep.create_dataset("dones", data=_ends(len(demo.actions)))
            ep.attrs["num_samples"] = len(demo.agentview)
            ep.attrs["model_file"] = demo.model_file
            ep.attrs["init_state"] = demo.states[0]
            total += len(demo.agentview)
        grp.attrs["num_demos"] = len(demos)
        grp.attrs["total"] = total


def write_nonoops_hdf5(path: str | os.PathLike[str], demos: dict[int, LiberoDemo]) -> None:
    """A file as OpenVLA's ``regenerate_libero_dataset.py`` writes it: no attributes, ``demo_<i>``
    for each kept original demo ``i`` (failed replays leave gaps)."""
    import h5py

    with h5py.File(path, "w") as fh:
        grp = fh.create_group("data")
        for i, demo in sorted(demos.items()):
            ep = grp.create_group(f"demo_{i}")
            _obs(ep, demo)
            ep.create_dataset("actions", data=demo.actions)
            ep.create_dataset("states", data=np.stack(demo.states))
            ep.create_dataset("robot_states", data=demo.robot_states)
            ep.create_dataset("rewards", data=_ends(len(demo.actions)))
            ep.create_dataset("dones", data=_ends(len(demo.actions)))


@dataclass
class LeRobotEpisode:
    """One episode as LeRobot's LIBERO conversions store it (images turned 180 degrees)."""

    image: NDArray[np.uint8]
    wrist: NDArray[np.uint8]
    state: NDArray[np.float32]
    actions: NDArray[np.float32]
    task: str


def encode_video(frames: NDArray[np.uint8], path: Path, fps: int) -> None:
    """An mp4 as LeRobot's ``encode_video_frames`` makes it: AV1 (libsvtav1), yuv420p, g=2, crf=30."""
    import imageio_ffmpeg

    path.parent.mkdir(parents=True, exist_ok=True)
    height, width = frames.shape[1:3]
    os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints its configuration otherwise
    writer = imageio_ffmpeg.write_frames(
        str(path),
        (width, height),
        fps=fps,
        codec="libsvtav1",
        pix_fmt_out="yuv420p",
        output_params=["-g", "2", "-crf", "30"],
        macro_block_size=1,
        ffmpeg_log_level="error",
    )
    writer.send(None)
    for frame in frames:
        writer.send(np.ascontiguousarray(frame))
    writer.close()


def _features(keys: dict[str, str], shape: tuple[int, int, int], dtype: str, fps: int) -> dict[str, Any]:
    camera: dict[str, Any] = {"dtype": dtype, "shape": list(shape), "names": ["height", "width", "channel"]}
    if dtype == "video":
        camera["info"] = {
            "video.height": shape[0],
            "video.width": shape[1],
            "video.codec": "av1",
            "video.pix_fmt": "yuv420p",
            "video.is_depth_map": False,
            "video.fps": fps,
            "video.channels": 3,
            "has_audio": False,
        }
    return {
        keys["image"]: camera,
        keys["wrist"]: dict(camera),
        keys["state"]: {"dtype": "float32", "shape": [8], "names": [keys["state"]]},
        keys["action"]: {"dtype": "float32", "shape": [7], "names": [keys["action"]]},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }


def _table(
    episodes: list[tuple[int, LeRobotEpisode]],
    keys: dict[str, str],
    dtype: str,
    fps: int,
    first_index: int,
    tasks: dict[str, int],
) -> Any:
    """The data parquet table as ``datasets`` writes it (Image structs, fixed-size float32 lists)."""
    import io

    import pyarrow as pa
    from PIL import Image

    value = {"_type": "Value"}
    hf: dict[str, Any] = {
        keys["state"]: {"feature": {**value, "dtype": "float32"}, "length": 8, "_type": "Sequence"},
        keys["action"]: {"feature": {**value, "dtype": "float32"}, "length": 7, "_type": "Sequence"},
        "timestamp": {**value, "dtype": "float32"},
        "frame_index": {**value, "dtype": "int64"},
        "episode_index": {**value, "dtype": "int64"},
        "index": {**value, "dtype": "int64"},
        "task_index": {**value, "dtype": "int64"},
    }
    columns: dict[str, list[Any]] = {name: [] for name in hf}
    cameras = [keys["image"], keys["wrist"]] if dtype == "image" else []
    for name in cameras:
        columns[name] = []
        hf = {name: {"_type": "Image"}, **hf}
    index = first_index
    for episode_index, ep in episodes:
        n = len(ep.actions)
        for k in range(n):
            for name, frames in zip(cameras, (ep.image, ep.wrist), strict=False):
                buffer = io.BytesIO()
                Image.fromarray(frames[k]).save(buffer, format="PNG")
                columns[name].append({"bytes": buffer.getvalue(), "path": None})
            columns[keys["state"]].append(ep.state[k].astype(np.float32).tolist())
            columns[keys["action"]].append(ep.actions[k].astype(np.float32).tolist())
            columns["timestamp"].append(float(np.float32(k / fps)))
            columns["frame_index"].append(k)
            columns["episode_index"].append(episode_index)
            columns["index"].append(index)
            columns["task_index"].append(tasks[ep.task])
            index += 1
    image = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    types = {name: image for name in cameras}
    types.update(
        {
            keys["state"]: pa.list_(pa.float32(), 8),
            keys["action"]: pa.list_(pa.float32(), 7),
            "timestamp": pa.float32(),
            "frame_index": pa.int64(),
            "episode_index": pa.int64(),
            "index": pa.int64(),
            "task_index": pa.int64(),
        }
    )
    order = [*cameras, *(n for n in hf if n not in cameras)]
    schema = pa.schema(
        [(n, types[n]) for n in order], metadata={"huggingface": json.dumps({"info": {"features": hf}})}
    )
    return pa.table({n: columns[n] for n in order}, schema=schema)


def _task_indices(episodes: list[LeRobotEpisode]) -> dict[str, int]:
    tasks: dict[str, int] = {}
    for ep in episodes:
        tasks.setdefault(ep.task, len(tasks))
    return tasks


def write_lerobot_v21(
    root: Path,
    episodes: list[LeRobotEpisode],
    *,
    fps: int = 10,
    camera_dtype: str = "video",
    keys: dict[str, str] | None = None,
) -> None:
    """A LeRobot v2.1 folder: one parquet (and one mp4 per camera) per episode, jsonl metadata.

    The default keys are ``physical-intelligence/libero``'s: ``image``, ``wrist_image``, ``state``,
    ``actions``."""
    import pyarrow.parquet as pq

    keys = keys or {"image": "image", "wrist": "wrist_image", "state": "state", "action": "actions"}
    tasks = _task_indices(episodes)
    shape = episodes[0].image.shape[1:]
    features = _features(keys, shape, camera_dtype, fps)
    (root / "meta").mkdir(parents=True, exist_ok=True)
    index = 0
    with open(root / "meta" / "episodes.jsonl", "w") as fe:
        for i, ep in enumerate(episodes):
            path = root / f"data/chunk-{i // 1000:03d}/episode_{i:06d}.parquet"
            path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(_table([(i, ep)], keys, camera_dtype, fps, index, tasks), path)
            index += len(ep.actions)
            if camera_dtype == "video":
                for key, frames in ((keys["image"], ep.image), (keys["wrist"], ep.wrist)):
                    encode_video(
                        frames, root / f"videos/chunk-{i // 1000:03d}/{key}/episode_{i:06d}.mp4", fps
                    )
            fe.write(json.dumps({"episode_index": i, "tasks": [ep.task], "length": len(ep.actions)}) + "\n")
    with open(root / "meta" / "tasks.jsonl", "w") as ft:
        for task, t in tasks.items():
            ft.write(json.dumps({"task_index": t, "task": task}) + "\n")
    info = {
        "codebase_version": "v2.1",
        "robot_type": "panda",
        "total_episodes": len(episodes),
        "total_frames": index,
        "total_tasks": len(tasks),
        "total_videos": 2 * len(episodes) if camera_dtype == "video" else 0,
        "total_chunks": 1,
        "chunks_size": 1000,
        "fps": fps,
        "splits": {"train": f"0:{len(episodes)}"},
        "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
        if camera_dtype == "video"
        else None,
        "features": features,
    }
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=4))


def write_lerobot_v30(
    root: Path, episodes: list[LeRobotEpisode], *, fps: int = 10, keys: dict[str, str] | None = None
) -> None:
    """A LeRobot v3.0 folder: every episode packed in ``file-000`` (data and one mp4 per camera),
    located through ``meta/episodes/chunk-000/file-000.parquet``; tasks in ``meta/tasks.parquet``.

    The default keys are LeRobot's own: ``observation.images.image``, ``observation.images.wrist_image``,
    ``observation.state``, ``action``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    keys = keys or {
        "image": "observation.images.image",
        "wrist": "observation.images.wrist_image",
        "state": "observation.state",
        "action": "action",
    }
    tasks = _task_indices(episodes)
    shape = episodes[0].image.shape[1:]
    data = root / "data/chunk-000/file-000.parquet"
    data.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(_table(list(enumerate(episodes)), keys, "video", fps, 0, tasks), data)
    for key, attr in ((keys["image"], "image"), (keys["wrist"], "wrist")):
        frames = np.concatenate([getattr(ep, attr) for ep in episodes])
        encode_video(frames, root / f"videos/{key}/chunk-000/file-000.mp4", fps)
    rows: dict[str, list[Any]] = {}
    start = 0
    for i, ep in enumerate(episodes):
        n = len(ep.actions)
        row = {
            "episode_index": i,
            "tasks": [ep.task],
            "length": n,
            "data/chunk_index": 0,
            "data/file_index": 0,
            "dataset_from_index": start,
            "dataset_to_index": start + n,
        }
        for key in (keys["image"], keys["wrist"]):
            row.update(
                {
                    f"videos/{key}/chunk_index": 0,
                    f"videos/{key}/file_index": 0,
                    f"videos/{key}/from_timestamp": start / fps,
                    f"videos/{key}/to_timestamp": (start + n) / fps,
                }
            )
        row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
        for name, value in row.items():
            rows.setdefault(name, []).append(value)
        start += n
    meta = root / "meta/episodes/chunk-000/file-000.parquet"
    meta.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(rows), meta)
    pq.write_table(
        pa.table({"task_index": list(tasks.values()), "__index_level_0__": list(tasks)}),
        root / "meta/tasks.parquet",
    )
    info = {
        "codebase_version": "v3.0",
        "robot_type": "panda",
        "total_episodes": len(episodes),
        "total_frames": start,
        "total_tasks": len(tasks),
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 500,
        "fps": fps,
        "splits": {"train": f"0:{len(episodes)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": _features(keys, shape, "video", fps),
    }
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=4))
