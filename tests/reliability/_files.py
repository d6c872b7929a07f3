"""Small files for the reliability tests: a harness demo file written without the simulator."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def demo_arrays(n: int = 25, seed: int = 0, images: int = 0) -> tuple[Any, Any, dict[str, Any]]:
    """States, actions and observations of one pick-and-place-like demo (open, then closed)."""
    rng = np.random.default_rng(seed)
    grip = np.r_[-np.ones(10), np.ones(n - 10)]  # approach open, then grasp and lift
    track = np.c_[np.linspace(40, 200, n), np.linspace(60, 180, n)].astype(np.int16)
    obs = {
        "eef_pos": rng.normal(size=(n, 3)),
        "eef_quat": rng.normal(size=(n, 4)),
        "gripper_qpos": rng.normal(size=(n, 2)),
        "joint_pos": rng.normal(size=(n, 7)),
        "grip_pixel": track,
    }
    if images:
        obs["agentview_image"] = rng.integers(0, 255, size=(n, images, images, 3), dtype=np.uint8)
    actions = np.c_[rng.uniform(-1, 1, size=(n, 6)), grip]
    return rng.normal(size=(n, 10)), actions, obs


def write_demo_file(
    path: Path, demos: int = 2, *, env_args: dict[str, Any] | None = None, images: int = 0
) -> Path:
    """A valid spr-demos file of ``demos`` lift demos."""
    from spr_reference.demos.recording import DemoWriter

    settings = (
        env_args
        if env_args is not None
        else {"task": {"family": "robosuite", "env_class": "Lift", "name": "lift"}}
    )
    with DemoWriter(path, task="lift", instruction="lift the red cube", env_args=settings) as writer:
        for i in range(demos):
            states, actions, obs = demo_arrays(seed=i, images=images)
            writer.add(states, actions, obs, success=True, init_state=i, instruction="lift the red cube")
    return path
