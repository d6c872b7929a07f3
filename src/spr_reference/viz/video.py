"""Write an annotated GIF (or MP4) of an episode with imageio.

Frames are :func:`~spr_reference.viz.annotate.annotate_frame` renderings of each captured frame.
``.gif`` needs only imageio (and Pillow, which it installs); ``.mp4`` (H.264) also needs
``imageio-ffmpeg`` (both come with the ``viz`` extra). Files are written atomically, with the
permissions of any new file (``0o666`` less the umask), not the private ones of a temporary file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from progress_monitor import install_hint
from progress_monitor.atomic import atomic_path
from spr_reference.viz.annotate import annotate_frame
from spr_reference.viz.timeline import FrameCapture, episode_frames

__all__ = ["annotated_frames", "save_video"]


def annotated_frames(result: Any, capture: FrameCapture, *, width: int = 384) -> list[NDArray[np.uint8]]:
    """The annotated frames of an episode, in step order."""
    return [annotate_frame(image, info, width=width) for image, info in episode_frames(result, capture)]


def save_video(
    result: Any, capture: FrameCapture, path: str | Path, *, fps: float = 8.0, width: int = 384
) -> Path:
    """Write the annotated episode to ``path`` (``.gif`` or ``.mp4``) and return it.

    Raises:
        ValueError: no frames were captured, or the suffix is neither ``.gif`` nor ``.mp4``.
        ImportError: ``.mp4`` without imageio-ffmpeg (the message says what to install).
    """
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise ImportError(f"videos need imageio: {install_hint('viz')}  (or pip install imageio)") from None
    path = Path(path)
    frames: list[Any] = annotated_frames(result, capture, width=width)
    if not frames:
        raise ValueError("no frames were captured: pass the FrameCapture as a hook to run_episode")
    if path.suffix not in (".gif", ".mp4"):
        raise ValueError(f"video suffix must be .gif or .mp4, actual value: {path.suffix!r}")
    if path.suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ImportError(f"MP4 needs imageio-ffmpeg: {install_hint('viz')}  (or write a .gif)") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    # Written next to the target and renamed, so a crash never leaves a half-written video.
    with atomic_path(path, keep_suffix=True) as tmp:  # imageio picks the format from the suffix
        if path.suffix == ".gif":
            imageio.mimsave(tmp, frames, duration=1000.0 / fps, loop=0)
        else:
            # H.264 in yuv420p needs even sides; pad to a multiple of 16 (ffmpeg's macro block).
            imageio.mimsave(tmp, [_pad16(f) for f in frames], fps=fps, macro_block_size=1)
    return path


def _pad16(frame: NDArray[np.uint8]) -> NDArray[np.uint8]:
    h, w = frame.shape[:2]
    return np.pad(frame, ((0, -h % 16), (0, -w % 16), (0, 0)), mode="edge")
