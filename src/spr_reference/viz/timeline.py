"""From a harness episode to frames: capture images during the run, then pair each with its plan.

``FrameCapture`` is a runner hook (``run_episode(..., hooks=[capture])``): it keeps the policy
image of every query step (what the policy saw, image perturbations included) and, with
``every=k``, renders an extra frame every ``k`` steps for a smoother video. ``episode_frames``
pairs each captured frame with the plan in force (the latest query at or before its step), the
instruction, the true grip pixel and the events (faults, anomalies, rewind start/end).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from progress_monitor import REWIND_INSTRUCTION
from spr_reference.viz.annotate import FrameInfo

__all__ = [
    "FAULT_BANNERS",
    "FAULT_BANNER_STEPS",
    "Event",
    "FrameCapture",
    "episode_events",
    "episode_frames",
    "fault_banner",
    "query_at",
    "query_info",
]


FAULT_BANNERS: Final = {
    "drop_object": "gripper forced open, the object drops",
    "knock_object": "the object is knocked away",
    "push_arm": "the arm is pushed",
    "block_arm": "the arm is blocked",
}
"""The banner shown on the video at each fault's moment, by fault kind."""

FAULT_BANNER_STEPS: Final = 16
"""How many control steps a fault's banner stays on the video (8 frames at ``every=2``)."""


class FrameCapture:
    """Runner hook that keeps images by control step.

    Args:
        every: also render a frame every ``every`` steps (0: only the policy's query images).

    Example:
        >>> capture = FrameCapture(every=2)
        >>> capture.frames
        {}
    """

    def __init__(self, every: int = 0) -> None:
        if every < 0:
            raise ValueError(f"every must be >= 0, actual value: {every}")
        self.every = every
        self.frames: dict[int, NDArray[np.uint8]] = {}
        self.grips: dict[int, tuple[int, int] | None] = {}

    def __call__(self, env: Any, observation: Any, action: Any) -> None:
        """Keep the observation's image (or render one every ``every`` steps)."""
        step = int(observation.step)
        if observation.image is not None:
            self.frames[step] = np.array(observation.image, dtype=np.uint8)
        elif self.every and step % self.every == 0:
            self.frames[step] = env.render()
        else:
            return
        grid = observation.grip_pixel.grid
        self.grips[step] = None if grid is None else (int(grid.x), int(grid.y))


def _point(p: Any) -> tuple[int, int]:
    return int(p.x), int(p.y)


def query_info(
    query: Any, step: int | None = None, events: tuple[str, ...] = (), status: str | None = None
) -> FrameInfo:
    """The :class:`FrameInfo` of one :class:`~spr_reference.loop.QueryTrace` (its plan, instruction, grip)."""
    plan = query.plan
    subtasks = tuple(
        (*_point(s.point), s.description or "") for s in ((plan.subtasks or ()) if plan is not None else ())
    )
    trajectory = tuple(_point(p) for p in ((plan.trajectory or ()) if plan is not None else ()))
    grip = None if query.true_grip_pixel is None else _point(query.true_grip_pixel)
    if status is None:
        status = "rewind" if query.instruction == REWIND_INSTRUCTION else "normal"
    return FrameInfo(
        step=query.step if step is None else step,
        instruction=query.instruction,
        count=None if plan is None else plan.count,
        subtasks=subtasks,
        trajectory=trajectory,
        grip=grip,
        status=status,
        events=events,
    )


@dataclass(frozen=True)
class Event:
    """One thing that happened.

    Attributes:
        step: the control step.
        kind: ``fault``, ``anomaly``, ``rewind_start``, ``rewind_end`` or ``success``.
        text: the line shown in the video and the rerun log.
        query: the index of the model query in force at ``step`` (the query that raised it, for
            monitor events); ``None`` before the first query.
    """

    step: int
    kind: str
    text: str
    query: int | None = None


def query_at(result: Any, step: int) -> int | None:
    """The index of the last query at or before ``step`` (``None`` before the first)."""
    index = bisect.bisect_right([q.step for q in result.queries], step) - 1
    return None if index < 0 else index


def episode_events(result: Any) -> list[Event]:
    """Faults, anomalies and rewind starts/ends of an :class:`~spr_reference.loop.EpisodeResult`, by step."""
    events = [
        Event(int(step), "fault", f"step {step}: fault {name} fired", query_at(result, int(step)))
        for name, step in result.faults
    ]
    for i, q in enumerate(result.queries):
        d = q.decision
        if d is None:
            continue
        if d.anomaly is not None:
            what = f"{d.anomaly.detector} fired at query {i}"
            if d.suppressed:
                what += f" (suppressed: {d.suppressed})"
            events.append(Event(q.step, "anomaly", f"step {q.step}: {what}", i))
        if d.rewind_started:
            mode = (
                "reverse replay"
                if getattr(d, "recovery_actions", None)
                else f"rewind: {REWIND_INSTRUCTION!r}"
            )
            events.append(Event(q.step, "rewind_start", f"step {q.step}: {mode} started", i))
        if d.rewind_ended:
            # The chunk of the last rewind query still runs under the rewind instruction: the
            # rewind is over when the next query gets the task instruction back.
            if i + 1 < len(result.queries):
                step = result.queries[i + 1].step
                events.append(
                    Event(step, "rewind_end", f"step {step}: rewind over, task instruction back", i + 1)
                )
            else:
                text = f"step {q.step}: last rewind query; the episode ended before the next"
                events.append(Event(q.step, "rewind_end", text, i))
    if result.success_step is not None:
        step = result.success_step
        events.append(Event(step, "success", f"step {step}: success", query_at(result, step)))
    return sorted(events, key=lambda e: e.step)


def episode_frames(result: Any, capture: FrameCapture) -> list[tuple[NDArray[np.uint8], FrameInfo]]:
    """Each captured frame with the plan in force at its step and the events so far."""
    events = episode_events(result)
    queries = list(result.queries)
    out = []
    for step in sorted(capture.frames):
        current = [q for q in queries if q.step <= step]
        so_far = tuple(e.text for e in events if e.step <= step)
        recent = {e.kind for e in events if step - 8 < e.step <= step}
        if not current:
            info = FrameInfo(step=step, instruction=queries[0].instruction if queries else "", events=so_far)
        else:
            q = current[-1]
            status = (
                "rewind"
                if q.instruction == REWIND_INSTRUCTION or ("rewind_start" in recent and step == q.step)
                else "anomaly"
                if "anomaly" in recent
                else "fault"
                if "fault" in recent
                else "normal"
            )
            info = query_info(q, step=step, events=so_far, status=status)
        grip = capture.grips.get(step)
        info = FrameInfo(**{**info.__dict__, "grip": grip, "banner": fault_banner(result, step)})
        out.append((capture.frames[step], info))
    return out


def fault_banner(result: Any, step: int) -> str | None:
    """The banner of a fault that fired in the last :data:`FAULT_BANNER_STEPS` steps, if any."""
    fired = [name for name, at in result.faults if int(at) <= step < int(at) + FAULT_BANNER_STEPS]
    return None if not fired else "fault: " + "; ".join(FAULT_BANNERS.get(n, n) for n in fired)
