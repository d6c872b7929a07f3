"""Harness HDF5 demonstrations as :class:`~spr_reference.curation.episode.DemoEpisode` values.

Reading and validation are the harness's own (:func:`spr_reference.demos.recording.read_demos`);
this module only maps a validated :class:`~spr_reference.demos.recording.Demo` onto an episode:
grip pixels from ``obs/grip_pixel`` (``-1`` = off-screen becomes NaN), frames from
``obs/agentview_image``, metric depth maps from ``obs/agentview_depth`` (as stored, float16) and wrist frames
from ``obs/eye_in_hand_image`` when recorded, a recovery demo's ``fault`` attribute into the
episode's ``meta`` (and so every record's), the gripper signal from the gripper command ``actions[:, 6]``,
the finger gap from ``obs/gripper_qpos`` (``q[0] - q[1]``),
and the task's goals from the recorded task settings (robosuite tasks by name; LIBERO tasks from the
goal section of their BDDL file, looked up by task name in the installed benchmark: a file path
written inside a demo file is never opened).
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Mapping
from typing import Any, Final

import numpy as np

from spr_reference.curation.episode import DemoEpisode, GoalSpec, TaskStructure

__all__ = [
    "episode_from_demo",
    "read_hdf5_episodes",
    "task_structure_from_bddl",
    "task_structure_from_settings",
]

_ROBOSUITE_GOALS: Final[dict[str, tuple[GoalSpec, ...]]] = {
    "Lift": (GoalSpec("lift", "red cube"),),
    "Stack": (GoalSpec("on", "red cube", "green cube"),),
}
_GOAL_SECTION: Final = re.compile(r"\(:goal(.*)", re.IGNORECASE | re.DOTALL)
_PREDICATE: Final = re.compile(r"\((\w+)((?:\s+[^\s()]+)*)\s*\)")


def task_structure_from_settings(env_args: Mapping[str, Any]) -> TaskStructure | None:
    """The goals of the recorded task, or ``None`` when they are not all pick-and-place.

    A LIBERO task's BDDL file is the installed benchmark's file for the recorded task name
    (``env_args["task"]["name"]``, e.g. ``"libero_object/3"``); the path recorded beside it is
    ignored. Without LIBERO installed, or for an unknown name, the result is ``None``.

    Example:
        >>> task_structure_from_settings({"task": {"family": "robosuite", "env_class": "Lift"}}).goals
        (GoalSpec(relation='lift', obj='red cube', target=None),)
    """
    task = env_args.get("task") if isinstance(env_args, Mapping) else None
    if not isinstance(task, Mapping):
        return None
    if task.get("family") == "robosuite":
        known = _ROBOSUITE_GOALS.get(str(task.get("env_class")))
        return TaskStructure(known) if known else None
    if task.get("family") != "libero" or not isinstance(task.get("name"), str):
        return None
    bddl = _installed_bddl(task["name"])
    if bddl is None:
        return None
    with open(bddl, encoding="utf-8") as fh:
        return task_structure_from_bddl(fh.read())


def _installed_bddl(name: str) -> str | None:
    """The installed benchmark's BDDL file of LIBERO task ``name``, or ``None``."""
    from spr_reference.sim.tasks import get_task

    try:
        spec = get_task(name)
    except (ImportError, KeyError):  # LIBERO not installed, or no such task
        return None
    return spec.bddl_file if spec.family == "libero" else None


def task_structure_from_bddl(text: str) -> TaskStructure | None:
    """The goals of a LIBERO BDDL problem, or ``None`` when they are not all ``On``/``In``.

    Example:
        >>> task_structure_from_bddl("(:goal (And (On akita_black_bowl_1 plate_1)))").goals
        (GoalSpec(relation='on', obj='akita black bowl', target='plate'),)
    """
    match = _GOAL_SECTION.search(text)
    if match is None:
        return None
    from spr_reference.expert.answer import describe  # the harness's own object naming

    goals: list[GoalSpec] = []
    for name, args in _PREDICATE.findall(match.group(1)):
        parts = args.split()
        if name.lower() == "and":
            continue
        if name.lower() not in ("on", "in") or len(parts) != 2:
            return None  # a drawer, a stove knob...: templates cannot describe it
        goals.append(GoalSpec(name.lower(), describe(parts[0]), describe(parts[1])))
    return TaskStructure(tuple(goals)) if goals else None


def episode_from_demo(
    demo: Any,
    *,
    task: TaskStructure | None,
    source: str = "",
    task_name: str = "",
    render_samples: int | None = None,
) -> DemoEpisode:
    """An episode from a harness ``Demo`` (see the module docstring for the mapping).

    ``render_samples``: the multisamples the file's frames were rendered with (``spr collect
    --render-samples``), kept in ``meta`` when set, so training can check them against the model's.
    """
    from spr_reference.demos.recording import DEPTH_KEY, IMAGE_KEY, WRIST_KEY

    pixels = np.asarray(demo.obs["grip_pixel"], dtype=np.float64)
    pixels[(pixels < 0).any(axis=1)] = np.nan
    frames = demo.obs.get(IMAGE_KEY)
    meta = {"source": source, "task": task_name, "init_state": demo.init_state, "success": demo.success}
    if getattr(demo, "fault", None) is not None:  # a recovery demo (spr collect --faults)
        meta["fault"] = demo.fault
    if render_samples is not None:  # frames without the scene's own multisampling
        meta["render_samples"] = render_samples
    return DemoEpisode(
        demo_id=demo.name,
        instruction=demo.instruction,
        actions=demo.actions,
        frames=frames,
        grip_pixels=pixels,
        task=task,
        meta=meta,
        depth=demo.obs.get(DEPTH_KEY),
        wrist_frames=demo.obs.get(WRIST_KEY),
        gripper_width=demo.obs["gripper_qpos"][:, 0] - demo.obs["gripper_qpos"][:, 1],
    )


def read_hdf5_episodes(path: str | os.PathLike[str], *, include_failed: bool = False) -> list[DemoEpisode]:
    """Every demo of a harness file as an episode (``/failed`` ones too when asked).

    Raises:
        spr_reference.demos.recording.DemoFileError: the file is missing or not a valid demo file.
    """
    from spr_reference.demos.recording import read_demos

    demo_file = read_demos(path)
    task = task_structure_from_settings(demo_file.env_args)
    config = demo_file.env_args.get("config")
    samples = config.get("render_samples") if isinstance(config, dict) else None
    out = []
    groups = [("", demo_file.demos)] + ([("failed/", demo_file.failed)] if include_failed else [])
    for prefix, demos in groups:
        for demo in demos:
            episode = episode_from_demo(
                demo, task=task, source=os.fspath(path), task_name=demo_file.task, render_samples=samples
            )
            if prefix:
                episode = dataclasses.replace(episode, demo_id=prefix + demo.name)
            out.append(episode)
    return out
