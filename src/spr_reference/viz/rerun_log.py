"""Save an episode as a rerun recording (``.rrd``), without a viewer.

Entities (timelines ``step``: control step, ``query``: model query index; an image or event is on
the query in force at its step, so both timelines scrub to the same moment):

==============================  ===========================================================
entity                          what
==============================  ===========================================================
``camera/image``                the policy image (every captured frame)
``camera/image/subtasks``       subtask goal points, numbered labels ``1: pick up the ...``
``camera/image/trajectory``     the planned trajectory (line strip + points)
``camera/image/grip``           the true grip site (projected)
``plan/remaining``              the remaining-subtask count (``rr.Scalars``)
``monitor/rewinding``           1 while the rewind instruction is in force, else 0
``monitor/events``              faults, anomalies, rewind start/end, success (``rr.TextLog``)
``instruction``                 the instruction given at each query (``rr.TextLog``)
==============================  ===========================================================

Points are logged in image pixels (the plan's 256-grid points scaled to the image). Open with
``rerun episode.rrd`` (the viewer is ``pip install rerun-sdk``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from progress_monitor import REWIND_INSTRUCTION, install_hint
from progress_monitor.atomic import atomic_path
from spr_reference.viz.timeline import FrameCapture, episode_events, query_at, query_info

__all__ = ["save_rerun"]


def _rerun() -> Any:
    try:
        import rerun as rr
    except ImportError:
        raise ImportError(
            f"rerun recordings need rerun-sdk: {install_hint('viz')}  "
            "(or pip install 'rerun-sdk>=0.41,<0.42')"
        ) from None
    return rr


def _set_time(rec: Any, step: int, query: int | None) -> None:
    """Put what is logged next at ``step`` and (when there is one) at the query in force."""
    rec.set_time("step", sequence=step)
    if query is None:
        rec.disable_timeline("query")
    else:
        rec.set_time("query", sequence=query)


def save_rerun(
    result: Any,
    capture: FrameCapture,
    path: str | Path,
    *,
    app_id: str = "spr_episode",
    title: str | None = None,
) -> Path:
    """Write the episode to ``path`` (``.rrd``) and return it.

    Args:
        result: the :class:`~spr_reference.loop.EpisodeResult`.
        capture: the :class:`FrameCapture` hook used during the run (its images).
        path: the ``.rrd`` file to write.
        app_id: the rerun application id.
        title: logged once to ``monitor/events`` at step 0 (e.g. the task and policy).
    """
    rr = _rerun()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:  # a kill mid-episode leaves no torn .rrd under the final name
        _record(rr, result, capture, tmp, app_id, title)
    return path


def _record(rr: Any, result: Any, capture: FrameCapture, path: Path, app_id: str, title: str | None) -> None:
    rec = rr.RecordingStream(app_id)
    rec.save(str(path))
    size = next(iter(capture.frames.values())).shape[1] if capture.frames else 256
    px = size / 256
    if title:
        _set_time(rec, 0, 0 if result.queries else None)
        rec.log("monitor/events", rr.TextLog(title, level="INFO"))
    for step, image in sorted(capture.frames.items()):
        _set_time(rec, step, query_at(result, step))
        rec.log("camera/image", rr.Image(image))
        grip = capture.grips.get(step)
        if grip is not None:
            rec.log(
                "camera/image/grip",
                rr.Points2D(
                    [[grip[0] * px, grip[1] * px]], radii=3.0, colors=[[255, 60, 200]], labels=["grip"]
                ),
            )
    for i, q in enumerate(result.queries):
        rec.set_time("step", sequence=q.step)
        rec.set_time("query", sequence=i)
        info = query_info(q)
        rec.log(
            "instruction",
            rr.TextLog(q.instruction, level="WARN" if q.instruction == REWIND_INSTRUCTION else "INFO"),
        )
        rec.log("monitor/rewinding", rr.Scalars(1.0 if q.instruction == REWIND_INSTRUCTION else 0.0))
        if info.count is not None:
            rec.log("plan/remaining", rr.Scalars(float(info.count)))
        if info.subtasks:
            rec.log(
                "camera/image/subtasks",
                rr.Points2D(
                    [[x * px, y * px] for x, y, _ in info.subtasks],
                    labels=[f"{k}: {label}" for k, (_, _, label) in enumerate(info.subtasks, start=1)],
                    radii=4.0,
                    colors=[[255, 210, 0]],
                    show_labels=True,
                ),
            )
        else:
            rec.log("camera/image/subtasks", rr.Clear(recursive=False))
        if info.trajectory:
            pts = [[x * px, y * px] for x, y in info.trajectory]
            rec.log("camera/image/trajectory", rr.LineStrips2D([pts], colors=[[0, 220, 255]], radii=1.0))
            rec.log("camera/image/trajectory/points", rr.Points2D(pts, radii=2.0, colors=[[0, 220, 255]]))
        else:
            rec.log("camera/image/trajectory", rr.Clear(recursive=True))
    for event in episode_events(result):
        _set_time(rec, event.step, event.query)
        level = {"fault": "WARN", "anomaly": "WARN", "rewind_start": "WARN"}.get(event.kind, "INFO")
        rec.log("monitor/events", rr.TextLog(event.text, level=level))
    rec.flush()
    rec.disconnect()
