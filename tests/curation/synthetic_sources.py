"""Synthetic demos in the public formats' own conventions (no simulator), and a fake scene lookup.

Each frame is black with a white 3 x 3 "gripper" square where the end effector projects, drawn in
the policy (harness) orientation and stored in the format's orientation, so a reader that turns
the frames and projects the positions correctly finds the square under its track.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

from spr_reference.curation import CameraProjection, GoalSpec, TaskStructure

from .dataset_writers import LeRobotEpisode, LiberoDemo

TASK = "libero_spatial/0"
NAME = "pick_up_the_black_bowl_between_the_plate_and_the_ramekin_and_place_it_on_the_plate"
INSTRUCTION = "pick up the black bowl between the plate and the ramekin and place it on the plate"
BDDL = f"/libero/bddl_files/libero_spatial/{NAME}.bddl"
BDDL_CONTENT = (
    "(define (problem LIBERO_Tabletop_Manipulation)\n  (:goal (And (On akita_black_bowl_1 plate_1))))"
)
STRUCTURE = TaskStructure((GoalSpec("on", "akita black bowl", "plate"),))
HELD = 0.006  # finger gap (m) of a held object
EMPTY = 0.0008  # a gripper closed on nothing


def camera(width: int, height: int) -> CameraProjection:
    """World ``x, y`` in ``[-0.5, 0.5]`` onto the whole image (policy orientation)."""
    return CameraProjection(
        np.array([[width, 0, 0, width / 2], [0, height, 0, height / 2], [0, 0, 0, 1.0]]), width, height
    )


class FakeScenes:
    """The one synthetic task; counts the cameras asked for."""

    def __init__(self) -> None:
        self.cameras: list[tuple[str, int, int]] = []

    def task_by_name(self, name: str, suites: Iterable[str] | None = None) -> str | None:
        return TASK if name == NAME and (suites is None or "libero_spatial" in suites) else None

    def task_by_instruction(self, instruction: str, suites: Iterable[str] | None = None) -> str | None:
        return TASK if instruction == INSTRUCTION else None

    def instruction(self, task: str) -> str:
        return INSTRUCTION

    def structure(self, task: str) -> TaskStructure | None:
        return STRUCTURE

    def camera(self, task: str, width: int, height: int) -> CameraProjection:
        self.cameras.append((task, width, height))
        return camera(width, height)


def gripper_pattern(kind: str, phase: int = 8) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gripper commands and finger gaps: ``"plain"`` (grasp, place), ``"empty"`` (closes on
    nothing, then grasps and places), ``"drop"`` (grasps, opens early, grasps again, places)."""
    if kind == "plain":
        command = [-1] * phase + [1] * 2 * phase + [-1] * phase
        gap = [0.08] * phase + [HELD] * 2 * phase + [0.08] * phase
    elif kind == "empty":
        command = [-1] * phase + [1] * phase + [-1] * phase + [1] * 2 * phase + [-1] * phase
        gap = [0.08] * phase + [EMPTY] * phase + [0.08] * phase + [HELD] * 2 * phase + [0.08] * phase
    elif kind == "drop":
        command = [-1] * phase + [1] * phase + [-1] * phase + [1] * 2 * phase + [-1] * phase
        gap = [0.08] * phase + [HELD] * phase + [0.08] * phase + [HELD] * 2 * phase + [0.08] * phase
    else:
        raise ValueError(kind)
    return np.asarray(command, dtype=np.float64), np.asarray(gap, dtype=np.float64)


def policy_frames(positions: NDArray[np.float64], size: int) -> NDArray[np.uint8]:
    """Black frames with the white square at each position's projection (policy orientation)."""
    pixels = np.floor(camera(size, size).to_pixels(positions)).astype(int)
    frames = np.zeros((len(positions), size, size, 3), dtype=np.uint8)
    for k, (col, row) in enumerate(pixels):
        frames[k, max(row - 1, 0) : row + 2, max(col - 1, 0) : col + 2] = 255
    return frames


def synthetic_libero_demo(seed: int, kind: str = "plain", size: int = 64) -> LiberoDemo:
    """A demo in LIBERO's conventions: OpenGL frames, ``obs[k]`` after ``actions[k]``."""
    rng = np.random.default_rng(seed)
    command, gap = gripper_pattern(kind)
    n = len(command)
    knots = rng.uniform(-0.4, 0.4, size=(4, 2))
    t = np.linspace(0, 3, n)
    ee_pos = np.c_[np.interp(t, range(4), knots[:, 0]), np.interp(t, range(4), knots[:, 1]), np.full(n, 0.9)]
    frames = policy_frames(ee_pos, size)[:, ::-1, ::-1]  # stored upside down
    fingers = np.c_[gap / 2, -gap / 2]
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    return LiberoDemo(
        actions=np.c_[rng.uniform(-0.5, 0.5, size=(n, 6)), command],
        states=rng.normal(size=(n, 12)),
        robot_states=np.c_[fingers, ee_pos, quat],
        agentview=np.ascontiguousarray(frames),
        eye_in_hand=np.ascontiguousarray(frames[:, :, ::-1]),
        ee_pos=ee_pos,
        ee_ori=np.zeros((n, 3)),
        gripper_states=fingers,
        joint_states=np.zeros((n, 7)),
    )


def lerobot_episode(demo: LiberoDemo, task: str = INSTRUCTION) -> LeRobotEpisode:
    """A no-noops demo as openpi's conversion stores it: frames turned 180 degrees, state 8-D."""
    return LeRobotEpisode(
        image=np.ascontiguousarray(demo.agentview[:, ::-1, ::-1]),
        wrist=np.ascontiguousarray(demo.eye_in_hand[:, ::-1, ::-1]),
        state=np.c_[demo.ee_pos, demo.ee_ori, demo.gripper_states].astype(np.float32),
        actions=demo.actions.astype(np.float32),
        task=task,
    )
