"""Visualisation of SPR episodes: rerun recordings and annotated GIF/MP4 videos.

Needs the ``viz`` extra (``pip install progress-monitor[viz]``: rerun-sdk, imageio, matplotlib).
Names load lazily::

    from spr_reference.viz import FrameCapture, save_rerun, save_video
    capture = FrameCapture(every=2)
    result = run_episode(env, policy, monitor, hooks=[capture])
    save_rerun(result, capture, "episode.rrd")
    save_video(result, capture, "episode.gif")
"""

from __future__ import annotations

import importlib
from typing import Any

_HOME = {
    "FrameCapture": "timeline",
    "FrameInfo": "annotate",
    "annotate_frame": "annotate",
    "annotated_frames": "video",
    "episode_events": "timeline",
    "episode_frames": "timeline",
    "save_rerun": "rerun_log",
    "save_video": "video",
}

__all__ = sorted(_HOME)


def __getattr__(name: str) -> Any:
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module 'spr_reference.viz' has no attribute {name!r}")
    return getattr(importlib.import_module(f"spr_reference.viz.{module}"), name)


def __dir__() -> list[str]:
    return __all__
