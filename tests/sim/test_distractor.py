"""Distractor objects: a free, seeded spot in view; the base layout untouched; tasks still work."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator

import numpy as np
import pytest
from pydantic import ValidationError

from spr_reference.conditions.perturbations import Distractor, ObjectLayout, PerturbationSet, SurfaceTexture
from spr_reference.sim.env import EnvConfig, SimEnv, make_env
from spr_reference.sim.state_map import ModelLayout, StateMap

pytestmark = pytest.mark.sim

_TABLE_TOP = 0.8  # robosuite's table_offset height


@pytest.fixture(scope="module")
def env() -> Iterator[SimEnv]:
    env = make_env("lift", EnvConfig(image_size=96))
    yield env
    env.close()


def _distracted(env: SimEnv, seed: int, state: int = 0, **spec: object) -> np.ndarray:
    env.set_perturbations(PerturbationSet(seed=seed, items=(Distractor(**spec),)))
    env.reset(state, render=False)
    return env.distractor_pose(0).pos


def test_distractor_rests_at_a_free_spot_in_view(env: SimEnv) -> None:
    pos = _distracted(env, seed=5)
    cube = env.object_extents("cube")
    body = env.sim.model.body_name2id(env.distractors[0])
    geom = env.sim.model.geom_name2id("distractor0_g0")
    half = env.sim.model.geom_size[geom]
    assert env.sim.model.geom_bodyid[geom] == body
    assert abs(pos[2] - (_TABLE_TOP + half[2])) < 0.003  # resting on the table after settling
    gap = np.maximum(np.maximum(cube.low[:2] - pos[:2], pos[:2] - cube.high[:2]), 0.0)
    assert np.linalg.norm(gap) >= np.hypot(half[0], half[1]) + 0.06 - 1e-9
    seen = env.project(pos)
    assert seen.visible and 3 < seen.col < 93 and 3 < seen.row < 93
    reach = np.linalg.norm(pos[:2] - env.robot_base_pos[:2])
    assert 0.3 <= reach <= 0.8
    assert env.distractors == ("distractor0_main",) and env.object_names == ("cube",)


def test_same_seed_same_placement_and_different_seeds_differ(env: SimEnv) -> None:
    a, b, c = _distracted(env, 5), _distracted(env, 5), _distracted(env, 6)
    state_a = env.get_state()
    assert np.array_equal(a, b) and not np.allclose(a, c)
    colour = env.sim.model.geom_rgba[env.sim.model.geom_name2id("distractor0_g0_vis")].copy()
    _distracted(env, 5)
    assert not np.array_equal(
        colour, env.sim.model.geom_rgba[env.sim.model.geom_name2id("distractor0_g0_vis")]
    )
    _distracted(env, 6)
    assert np.array_equal(env.get_state(), state_a)  # model edits (size, colour) are undone first


def test_base_state_keeps_objects_and_robot_where_they_were(env: SimEnv) -> None:
    env.set_perturbations(None)
    nominal = env.reset(3, render=False)
    nominal_state = env.get_state()
    _distracted(env, seed=1, state=3)
    moved = env.observe(render=False)
    np.testing.assert_allclose(moved.objects["cube"].pos, nominal.objects["cube"].pos, atol=1e-6)
    np.testing.assert_allclose(moved.joint_pos, nominal.joint_pos, atol=1e-6)
    np.testing.assert_allclose(moved.eef_pos, nominal.eef_pos, atol=1e-6)
    assert env.get_state().size == nominal_state.size + 7 + 6  # one free joint more
    env.set_perturbations(None)
    again = env.reset(3, render=False)
    assert np.array_equal(env.get_state(), nominal_state)  # the base model is back, bit for bit
    assert np.array_equal(again.joint_pos, nominal.joint_pos)


def test_recorded_states_and_settings_describe_the_distractor(env: SimEnv) -> None:
    _distracted(env, seed=2, count=2, shape="cylinder")
    state = env.get_state()
    env.step(np.zeros(7))
    env.set_state(state)
    assert np.array_equal(env.get_state(), state)
    settings = json.loads(env.settings_json())
    assert settings["state_dim"] == state.size
    restored = PerturbationSet.model_validate(settings["perturbations"])
    assert restored.distractor == Distractor(count=2, shape="cylinder")
    assert len(env.distractors) == 2
    env.set_perturbations(None)


def test_layout_and_distractor_compose(env: SimEnv) -> None:
    env.set_perturbations(PerturbationSet(seed=4, items=(ObjectLayout(shift=0.03), Distractor())))
    env.reset(0, render=False)
    pos, cube = env.distractor_pose(0).pos, env.object_pose("cube").pos
    assert np.linalg.norm(pos[:2] - cube[:2]) > 0.08
    env.set_perturbations(None)


@pytest.mark.parametrize("state", [0, 9])
def test_expert_still_lifts_the_cube(env: SimEnv, state: int) -> None:
    from spr_reference.expert.scripted import ScriptedExpert
    from spr_reference.loop.runner import run_episode

    env.set_perturbations(PerturbationSet(seed=state, items=(Distractor(),)))
    result = run_episode(env, ScriptedExpert(env), init_state=state, render=False)
    env.set_perturbations(None)
    assert result.success


def test_libero_scene_with_a_distractor_resets_and_steps() -> None:
    with make_env("libero_object/0", EnvConfig(image_size=64)) as env:
        nominal = env.reset(0)
        goals, names = env.goals, env.object_names
        env.set_perturbations(
            PerturbationSet(seed=3, items=(Distractor(), SurfaceTexture(surfaces=("floor",))))
        )
        obs = env.reset(0)
        assert obs.image is not None and not np.array_equal(obs.image, nominal.image)
        for name in names:
            np.testing.assert_allclose(obs.objects[name].pos, nominal.objects[name].pos, atol=1e-4)
        start = env.distractor_pose(0).pos
        assert env.project(start).visible
        for _ in range(5):
            obs = env.step(np.zeros(7))
        assert np.linalg.norm(env.distractor_pose(0).pos - start) < 1e-3  # at rest on the floor
        assert env.goals == goals and env.object_names == names and not env.check_success()


def test_one_distractor_per_set_and_sizes_are_checked() -> None:
    with pytest.raises(ValidationError, match=re.escape("at most one Distractor")):
        PerturbationSet(items=(Distractor(), Distractor(count=2)))
    with pytest.raises(ValidationError, match=re.escape("half_size must be in (0, 0.15] m, actual value")):
        Distractor(half_size=(0.02, 0.0, 0.02))
    pset = PerturbationSet(seed=9, items=(Distractor(shape="cylinder", count=3, scale=(1, 1)),))
    assert PerturbationSet.model_validate_json(pset.model_dump_json()) == pset


def test_state_map_copies_base_joints_by_name(env: SimEnv) -> None:
    env.set_perturbations(None)
    base = ModelLayout.of(env.sim.model)
    env.set_perturbations(PerturbationSet(items=(Distractor(),)))
    mapping = StateMap(base, env.sim.model)
    state = env.init_states[4]
    full = mapping.expand(state)
    joint = mapping.target.joints["distractor0_joint0"]
    assert full.size == base.state_dim + 13 and np.array_equal(
        full[: state.size - base.nv], state[: -base.nv]
    )
    assert np.array_equal(full[1 + joint[0] : 1 + joint[0] + 7], env.sim.model.qpos0[joint[0] : joint[0] + 7])
    env.set_perturbations(None)
    with pytest.raises(
        ValueError, match=re.escape("a state must have 32 (base model) or 45 (edited model) values")
    ):
        mapping.expand(np.zeros(3))
