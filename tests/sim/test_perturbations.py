"""Perturbations: same seed, same state; each one changes what it should; specs round-trip."""

from __future__ import annotations

import numpy as np
import pytest

from spr_reference.conditions.perturbations import (
    CameraPose,
    Distractor,
    ImageBlur,
    ImageNoise,
    Lighting,
    ObjectLayout,
    Paraphrase,
    PerturbationSet,
    RobotInitJoints,
    SurfaceColor,
    SurfaceTexture,
)
from spr_reference.sim.env import SimEnv

pytestmark = pytest.mark.sim

ALL = (
    CameraPose(max_yaw_deg=12, max_pitch_deg=4, distance_scale=(0.9, 1.1)),
    RobotInitJoints(norm=0.1),
    Lighting(),
    SurfaceColor(),
    SurfaceTexture(),
    ObjectLayout(shift=0.03),
    Distractor(),
    Paraphrase(),
    ImageNoise(sigma=6),
    ImageBlur(sigma=0.8),
)


def _snapshot(
    env: SimEnv, pset: PerturbationSet | None, state: int = 0
) -> tuple[np.ndarray, np.ndarray, str]:
    env.set_perturbations(pset)
    obs = env.reset(state)
    assert obs.image is not None
    return env.get_state(), obs.image, env.instruction


def test_same_seed_same_state_and_image(libero_env: SimEnv) -> None:
    pset = PerturbationSet(seed=7, items=ALL)
    a, b = _snapshot(libero_env, pset), _snapshot(libero_env, pset)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]
    c = _snapshot(libero_env, PerturbationSet(seed=8, items=ALL))
    assert not np.array_equal(a[0], c[0]) and not np.array_equal(a[1], c[1])
    nominal = _snapshot(libero_env, None)
    assert not np.array_equal(a[1], nominal[1])
    assert nominal[2] == libero_env.task.instruction
    libero_env.set_perturbations(None)


@pytest.mark.parametrize("spec", ALL, ids=lambda s: s.kind)
def test_each_perturbation_changes_the_episode(lift_env: SimEnv, spec: object) -> None:
    state, image, text = _snapshot(lift_env, None)
    p_state, p_image, p_text = _snapshot(lift_env, PerturbationSet(seed=1, items=(spec,)))
    lift_env.set_perturbations(None)
    changed = (not np.array_equal(state, p_state), not np.array_equal(image, p_image), text != p_text)
    assert any(changed), spec
    if isinstance(
        spec, (CameraPose, Lighting, SurfaceColor, SurfaceTexture, Distractor, ImageNoise, ImageBlur)
    ):
        assert changed[1]  # the policy image changes
    if isinstance(spec, Paraphrase):
        assert p_text != text and "cube" in p_text
    # The model edits are undone at the next nominal reset.
    again = _snapshot(lift_env, None)
    assert np.array_equal(again[0], state) and np.array_equal(again[1], image)


def test_robot_init_offset_has_the_requested_norm(lift_env: SimEnv) -> None:
    lift_env.set_perturbations(None)
    lift_env.reset(0, render=False)
    nominal = lift_env.observe(render=False).joint_pos
    lift_env.set_perturbations(PerturbationSet(seed=2, items=(RobotInitJoints(norm=0.2),)))
    moved = lift_env.reset(0, render=False).joint_pos
    lift_env.set_perturbations(None)
    assert abs(float(np.linalg.norm(moved - nominal)) - 0.2) < 0.03  # settling moves it a little


def test_camera_pose_moves_the_projection(lift_env: SimEnv) -> None:
    lift_env.set_perturbations(None)
    base = lift_env.reset(0, render=False).grip_pixel
    lift_env.set_perturbations(PerturbationSet(seed=3, items=(CameraPose(max_yaw_deg=15),)))
    moved = lift_env.reset(0, render=False).grip_pixel
    lift_env.set_perturbations(None)
    assert abs(base.col - moved.col) + abs(base.row - moved.row) > 1.0


def test_perturbation_sets_round_trip_through_json() -> None:
    pset = PerturbationSet(seed=11, items=ALL)
    assert PerturbationSet.model_validate_json(pset.model_dump_json()) == pset
