"""Decoding a run of frames from an mp4 (AV1, H.264, ...) with the ``ffmpeg`` that imageio-ffmpeg
ships, one process per call and one frame in memory at a time beyond the result.

Example:
    >>> frames = decode_frames("videos/chunk-000/image/episode_000000.mp4", 0.0, 120, 10)  # doctest: +SKIP
    >>> frames.shape  # doctest: +SKIP
    (120, 256, 256, 3)
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spr_reference.curation.sources.base import SourceError

__all__ = ["decode_frames"]


def _imageio_ffmpeg() -> Any:
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ImportError(
            "decoding LeRobot videos needs imageio-ffmpeg: pip install progress-monitor[data]"
        ) from None
    return imageio_ffmpeg


def decode_frames(path: str | os.PathLike[str], start: float, count: int, fps: float) -> NDArray[np.uint8]:
    """``count`` RGB frames ``(count, H, W, 3)`` uint8 of ``path``, from the frame at ``start`` s.

    The seek lands a quarter frame before ``start`` so rounding in the stored timestamps never
    skips the first frame; ffmpeg then decodes from the previous key frame and drops what comes
    before.

    Raises:
        SourceError: the file is missing, cannot be decoded, or holds fewer frames.
    """
    if count < 1:
        raise ValueError(f"count must be >= 1, actual value: {count}")
    if not os.path.isfile(path):
        raise SourceError(os.fspath(path), "no such video file")
    seek = max(0.0, start - 0.25 / fps)
    reader = _imageio_ffmpeg().read_frames(
        os.fspath(path),
        pix_fmt="rgb24",
        input_params=["-ss", f"{seek:.6f}"] if seek > 0 else [],
        output_params=["-frames:v", str(count)],
    )
    try:
        meta = next(reader)
        width, height = meta["size"]
        out = np.empty((count, height, width, 3), dtype=np.uint8)
        got = 0
        for buffer in reader:
            if got < count:
                out[got] = np.frombuffer(buffer, dtype=np.uint8).reshape(height, width, 3)
            got += 1
    except (OSError, RuntimeError, StopIteration) as err:
        raise SourceError(os.fspath(path), f"cannot decode the video ({err})") from None
    finally:
        reader.close()
    if got < count:
        raise SourceError(
            os.fspath(path), f"holds {got} frames from {start:.3f} s, but {count} were expected"
        )
    return out
