"""Fresh LIBERO initial states: objects on a fixture stand where that fixture stands.

LIBERO's placement samplers put an object "on" or "in" a fixture's region (a bowl on the stove,
in the cabinet's top drawer, on top of the cabinet) at ``fixture position + R(fixture quat) @
site position``, reading the site's position from the simulator. That is right on a hard reset,
where the model holds every fixture at the MJCF's origin, and wrong on a soft reset, where the
fixture stands where the previous reset put it (its position counted twice: the object floats
beside the scene). The harness resets softly and keeps every fixture at one pose for all
episodes, so a fresh state is sampled with the fixtures at the origin, and then every object
LIBERO placed relative to a fixture (directly, or on an object so placed) is carried with that
fixture, rigidly, from the pose the sampler drew to the episode's pose.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FixturePoses",
    "carry_to_fixture_poses",
    "fixture_poses",
    "objects_on_fixtures",
    "place_at_origin",
    "reset_with_fixtures_at_origin",
]

FixturePoses = dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]
"""Fixture name -> (position, quaternion ``w, x, y, z``) of its root body."""


def _fixture_ids(rs_env: Any) -> dict[str, int]:
    model = rs_env.sim.model
    return {name: model.body_name2id(obj.root_body) for name, obj in rs_env.fixtures_dict.items()}


def fixture_poses(rs_env: Any) -> FixturePoses:
    """The current pose of every fixture's root body."""
    model = rs_env.sim.model
    return {n: (model.body_pos[i].copy(), model.body_quat[i].copy()) for n, i in _fixture_ids(rs_env).items()}


def place_at_origin(rs_env: Any) -> None:
    """Put every fixture at the MJCF's pose (origin, no rotation), as a hard reset has them."""
    model = rs_env.sim.model
    for i in _fixture_ids(rs_env).values():
        model.body_pos[i] = 0.0
        model.body_quat[i] = (1.0, 0.0, 0.0, 0.0)
    rs_env.sim.forward()


def objects_on_fixtures(rs_env: Any) -> dict[str, str]:
    """Movable object -> the fixture LIBERO places it relative to (through other objects too)."""
    fixtures = set(rs_env.fixtures_dict)
    carried: dict[str, str] = {}
    on_sites = rs_env.conditional_placement_initializer
    for name, sampler in on_sites.samplers.items():
        reference = (on_sites.sample_args[name] or {}).get("reference")
        if reference in fixtures:
            carried |= {obj.name: reference for obj in sampler.mujoco_objects}
    on_objects = rs_env.conditional_placement_on_objects_initializer
    changed = True
    while changed:  # an object on an object on a fixture: follow the chain
        changed = False
        for name, sampler in on_objects.samplers.items():
            reference = (on_objects.sample_args[name] or {}).get("reference")
            for obj in sampler.mujoco_objects:
                if reference in carried and obj.name not in carried:
                    carried[obj.name] = carried[reference]
                    changed = True
    return carried


def carry_to_fixture_poses(
    rs_env: Any, carried: dict[str, str], drawn: FixturePoses, target: FixturePoses
) -> None:
    """Move each carried object with its fixture from the ``drawn`` pose to the ``target`` pose."""
    data = rs_env.sim.data
    for obj_name, fixture in carried.items():
        joint = rs_env.objects_dict[obj_name].joints[-1]
        qpos = np.asarray(data.get_joint_qpos(joint), dtype=np.float64)
        (p0, q0), (p1, q1) = drawn[fixture], target[fixture]
        relative = np.empty(4)  # q1 * q0^-1: the fixture's rotation from drawn to target
        inverse = np.empty(4)
        mujoco.mju_negQuat(inverse, q0)
        mujoco.mju_mulQuat(relative, q1, inverse)
        pos = np.empty(3)
        mujoco.mju_rotVecQuat(pos, qpos[:3] - p0, relative)
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, relative, qpos[3:7])
        data.set_joint_qpos(joint, np.concatenate([pos + p1, quat]))


def reset_with_fixtures_at_origin(
    rs_env: Any, reset: Callable[[], Any], apply_episode_pose: Callable[[], None]
) -> None:
    """Run LIBERO's sampling ``reset`` with the fixtures at the origin, then put every fixture back
    at the episode's pose (``apply_episode_pose``), carrying the objects LIBERO placed on it."""
    apply_episode_pose()
    target = fixture_poses(rs_env)
    place_at_origin(rs_env)
    reset()
    drawn = fixture_poses(rs_env)
    apply_episode_pose()
    carry_to_fixture_poses(rs_env, objects_on_fixtures(rs_env), drawn, target)
