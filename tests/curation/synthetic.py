"""Synthetic pick-and-place episodes for the curation tests (seeded)."""

from __future__ import annotations

import numpy as np

from spr_reference.curation import DemoEpisode, GoalSpec, TaskStructure


def synthetic_episode(
    seed: int = 0,
    *,
    n_goals: int = 1,
    frames_per_phase: int = 12,
    tail: int = 6,
    images: bool = False,
    demo_id: str = "demo_0",
    size: int = 32,
) -> DemoEpisode:
    """A pick-and-place demo: per goal, approach (open) then carry (closed), then a tail (open).

    The grip track moves linearly between random waypoints on the grid; actions carry small random
    deltas and the gripper command.
    """
    rng = np.random.default_rng(seed)
    grip = []
    for _ in range(n_goals):
        grip += [-1.0] * frames_per_phase + [1.0] * frames_per_phase
    grip += [-1.0] * tail
    n = len(grip)
    waypoints = rng.uniform(20, 230, size=(2 * n_goals + 2, 2))
    knots = np.linspace(0, n - 1, len(waypoints))
    t = np.arange(n)
    track = np.c_[np.interp(t, knots, waypoints[:, 0]), np.interp(t, knots, waypoints[:, 1])]
    actions = np.c_[rng.uniform(-1, 1, size=(n, 6)), grip]
    goals = tuple(GoalSpec("on", f"object {i}", f"target {i}") for i in range(n_goals))
    frames = None
    if images:
        frames = rng.integers(0, 255, size=(n, size, size, 3), dtype=np.uint8)
    return DemoEpisode(
        demo_id=demo_id,
        instruction="put the objects on the targets",
        actions=actions,
        grip_pixels=track,
        frames=frames,
        task=TaskStructure(goals),
        meta={"seed": seed},
    )
