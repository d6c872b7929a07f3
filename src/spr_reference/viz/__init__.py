"""Visualisation of SPR episodes: rerun recordings and annotated GIF/MP4 videos.

Needs the ``viz`` extra (``pip install -e ".[viz]"`` from a clone: rerun-sdk, imageio, matplotlib).
Names load lazily::

    from spr_reference.viz import FrameCapture, save_rerun, save_video
    capture = FrameCapture(every=2)
    result = run_episode(env, policy, monitor, hooks=[capture])
    save_rerun(result, capture, "episode.rrd")
    save_video(result, capture, "episode.gif")
"""

from __future__ import annotations

from spr_reference._lazy import lazy_exports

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

__all__, __getattr__, __dir__ = lazy_exports(__name__, _HOME, globals())
