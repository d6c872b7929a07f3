"""The ``+home`` recovery: the env's home pose, the pose controller's chunks, the policy wrapper."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from progress_monitor import REWIND_INSTRUCTION
from spr_reference.conditions.perturbations import PerturbationSet, RobotInitJoints
from spr_reference.expert.home import HomeRewind, home_actions
from spr_reference.sim.env import SimEnv

UP = np.array([0.0, 0.0, 0.0, 1.0])  # identity, x-y-z-w


def _angle(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(np.degrees(Rotation.from_matrix(a @ b.T).magnitude()))


def test_home_pose_is_the_start_of_the_episode_without_the_robot_init_offset(libero_env: SimEnv) -> None:
    libero_env.set_perturbations(None)
    nominal = libero_env.reset(0, render=False)
    home_pos, home_rot = libero_env.home_pose
    assert np.array_equal(home_pos, nominal.eef_pos) and np.array_equal(home_rot, libero_env.grip_rotation)
    libero_env.set_perturbations(PerturbationSet(seed=2, items=(RobotInitJoints(norm=0.2),)))
    try:
        moved = libero_env.reset(0, render=False)
        again_pos, again_rot = libero_env.home_pose
    finally:
        libero_env.set_perturbations(None)
    assert np.array_equal(again_pos, home_pos) and np.array_equal(again_rot, home_rot)
    assert np.linalg.norm(moved.eef_pos - home_pos) > 0.02  # the offset moved the arm away


def test_measuring_the_unperturbed_start_leaves_the_episode_unchanged(
    libero_env: SimEnv, monkeypatch: pytest.MonkeyPatch
) -> None:
    def episode() -> list[NDArray[np.float64]]:
        obs = libero_env.reset(1, render=False)
        states = [libero_env.get_state()]
        for step in range(12):
            action = np.zeros(7)
            action[step % 3] = 0.5
            obs = libero_env.step(action, render=False)
            states.append(libero_env.get_state())
        return [*states, obs.eef_pos]

    libero_env.set_perturbations(PerturbationSet(seed=4, items=(RobotInitJoints(norm=0.1),)))
    try:
        measured = episode()
        monkeypatch.setattr(libero_env, "_unperturbed_start", lambda: (np.zeros(3), np.eye(3)))
        unmeasured = episode()
    finally:
        libero_env.set_perturbations(None)
    assert all(np.array_equal(a, b) for a, b in zip(measured, unmeasured, strict=True))


def test_home_pose_needs_a_reset() -> None:
    from spr_reference.sim.env import EnvConfig, make_env

    env = make_env("lift", EnvConfig(image_size=64))
    try:
        with pytest.raises(RuntimeError, match=re.escape("home_pose is known after the first reset()")):
            _ = env.home_pose
    finally:
        env.close()


def test_the_controller_brings_an_offset_arm_home(lift_env: SimEnv) -> None:
    lift_env.set_perturbations(PerturbationSet(seed=5, items=(RobotInitJoints(norm=0.2),)))
    try:
        obs = lift_env.reset(0, render=False)
        home_pos, home_rot = lift_env.home_pose
        start = (float(np.linalg.norm(obs.eef_pos - home_pos)), _angle(lift_env.grip_rotation, home_rot))
        for _ in range(3):  # the three queries of 8 steps of one default rewind
            for action in home_actions(obs.eef_pos, obs.eef_quat, lift_env.home_pose, 8):
                obs = lift_env.step(action, render=False)
        end = (float(np.linalg.norm(obs.eef_pos - home_pos)), _angle(lift_env.grip_rotation, home_rot))
    finally:
        lift_env.set_perturbations(None)
    assert start[0] > 0.02 or start[1] > 3.0
    assert end[0] < 0.01 and end[1] < 1.0, (start, end)


@pytest.mark.parametrize(
    ("pos", "expect"),
    [
        ((0.0, 0.0, 0.9), "up"),  # straight below home: up
        ((0.2, 0.0, 0.9), "up"),  # low and far: rises first, no sideways move
        ((0.2, 0.0, 0.99), "back"),  # near home's height: straight back
    ],
)
def test_the_way_back_rises_first_when_low_and_far(pos: tuple[float, float, float], expect: str) -> None:
    home = (np.array([0.0, 0.0, 1.0]), np.eye(3))
    first = home_actions(np.array(pos), UP, home, 8)[0]
    if expect == "up":
        assert first[2] > 0 and first[0] == 0.0
    else:
        assert first[0] < 0
    assert first[6] == -1.0 and np.all(first[3:6] == 0.0)


def test_the_chunk_turns_towards_the_home_rotation() -> None:
    home = (np.zeros(3), np.eye(3))
    turned = Rotation.from_rotvec([0.0, 0.0, 0.3]).as_quat()  # 0.3 rad about z
    chunk = home_actions(np.zeros(3), turned, home, 4)
    assert np.all(chunk[:, 5] < 0) and np.all(chunk[:, 3:5] == 0.0)


def test_a_chunk_needs_a_step() -> None:
    with pytest.raises(ValueError, match=re.escape("steps must be >= 1, actual value: 0")):
        home_actions(np.zeros(3), UP, (np.zeros(3), np.eye(3)), 0)


@settings(max_examples=60, deadline=None)
@given(
    pos=st.tuples(*[st.floats(-0.5, 0.5)] * 3),
    rotvec=st.tuples(*[st.floats(-1.5, 1.5)] * 3),
    steps=st.integers(1, 16),
)
def test_every_chunk_is_a_valid_open_gripper_action(
    pos: tuple[float, float, float], rotvec: tuple[float, float, float], steps: int
) -> None:
    home = (np.array([0.0, 0.0, 0.2]), np.eye(3))
    chunk = home_actions(np.array(pos), Rotation.from_rotvec(rotvec).as_quat(), home, steps)
    assert chunk.shape == (steps, 7) and np.all(np.isfinite(chunk))
    assert np.all(np.abs(chunk[:, :6]) <= 1.0) and np.all(chunk[:, 6] == -1.0)


@dataclass(frozen=True)
class _Out:
    text: str
    actions: NDArray[np.float64]


@dataclass(frozen=True)
class _Obs:
    eef_pos: NDArray[np.float64]
    eef_quat: NDArray[np.float64]


class _Policy:
    def __init__(self) -> None:
        self.calls: list[str] = []
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def __call__(self, observation: _Obs, instruction: str) -> _Out:
        self.calls.append(instruction)
        return _Out(f"answer to {instruction}", np.full((5, 7), 0.5))


class _Env:
    home_pose = (np.array([0.0, 0.0, 1.0]), np.eye(3))


def test_the_wrapper_changes_only_the_rewind_chunks() -> None:
    inner = _Policy()
    policy = HomeRewind(inner, _Env())
    obs = _Obs(np.array([0.1, 0.0, 0.95]), UP)
    task = inner(obs, "pick it up")  # what the bare policy says
    inner.calls.clear()
    same = policy(obs, "pick it up")
    assert same.text == task.text and np.array_equal(same.actions, task.actions)
    back = policy(obs, REWIND_INSTRUCTION)
    assert back.text == "answer to return to initial position"  # the monitor reads the policy's plan
    assert np.array_equal(back.actions, home_actions(obs.eef_pos, obs.eef_quat, _Env.home_pose, 5))
    assert inner.calls == ["pick it up", REWIND_INSTRUCTION]
    policy.reset()
    assert inner.resets == 1


def test_the_wrapper_takes_answer_action_pairs_and_its_own_rewind_instruction() -> None:
    def pair_policy(observation: _Obs, instruction: str) -> tuple[str, NDArray[np.float64]]:
        return "plan", np.zeros((3, 7))

    policy = HomeRewind(pair_policy, _Env(), rewind_instruction="go home")
    obs = _Obs(np.array([0.0, 0.0, 0.9]), UP)
    answer, actions = policy(obs, "go home")
    assert answer == "plan" and actions.shape == (3, 7) and actions[0, 2] > 0
    assert np.array_equal(policy(obs, REWIND_INSTRUCTION)[1], np.zeros((3, 7)))  # not its instruction
    policy.reset()  # a policy without reset() is fine
