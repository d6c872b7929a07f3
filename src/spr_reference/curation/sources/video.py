"""Decoding a run of frames from an mp4 (AV1, H.264, ...) with the ``ffmpeg`` that imageio-ffmpeg
ships: one process per call, its raw RGB output read in one piece.

Example:
    >>> path = "videos/chunk-000/image/episode_000000.mp4"
    >>> frames = decode_frames(path, 0.0, 120, 10, (256, 256))  # doctest: +SKIP
    >>> frames.shape  # doctest: +SKIP
    (120, 256, 256, 3)
"""

from __future__ import annotations

import os
import subprocess
from typing import Any

import numpy as np
from numpy.typing import NDArray

from progress_monitor import install_hint
from spr_reference.curation.sources.base import SourceError

__all__ = ["decode_frames"]


def _ffmpeg() -> str:
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ImportError(f"decoding LeRobot videos needs imageio-ffmpeg: {install_hint('data')}") from None
    exe: Any = imageio_ffmpeg.get_ffmpeg_exe()
    return str(exe)


def decode_frames(
    path: str | os.PathLike[str], start: float, count: int, fps: float, size: tuple[int, int]
) -> NDArray[np.uint8]:
    """``count`` RGB frames ``(count, height, width, 3)`` uint8 of ``path`` from the frame at ``start`` s.

    ``size`` is ``(height, width)`` of the video (LeRobot's feature ``shape``). The seek lands a
    quarter frame before ``start`` so rounding in stored timestamps never skips the first frame;
    ffmpeg decodes from the previous key frame and drops what comes before.

    Raises:
        SourceError: the file is missing, cannot be decoded, or holds fewer frames.
    """
    if count < 1:
        raise ValueError(f"count must be >= 1, actual value: {count}")
    name = os.fspath(path)
    if not os.path.isfile(name):
        raise SourceError(name, "no such video file")
    height, width = size
    seek = max(0.0, start - 0.25 / fps)
    command = [_ffmpeg(), "-v", "error", "-nostdin"]
    command += ["-ss", f"{seek:.6f}"] if seek > 0 else []
    command += ["-i", name, "-frames:v", str(count), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"]
    done = subprocess.run(command, capture_output=True, check=False)
    if done.returncode != 0:
        detail = done.stderr.decode("utf-8", "replace").strip().splitlines()
        raise SourceError(name, f"cannot decode the video ({detail[-1] if detail else done.returncode})")
    frame = height * width * 3
    got = len(done.stdout) // frame
    if len(done.stdout) % frame:
        raise SourceError(name, f"decoded frames are not {width} x {height} (the dataset's feature shape)")
    if got < count:
        raise SourceError(name, f"holds {got} frames from {start:.3f} s, but {count} were expected")
    return np.frombuffer(done.stdout, dtype=np.uint8).reshape(count, height, width, 3)
