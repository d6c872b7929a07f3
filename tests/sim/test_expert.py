"""The scripted expert succeeds on a few initial states per task family and writes SPR answers."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from progress_monitor import REWIND_INSTRUCTION, Plan, format_plan, parse_plan
from spr_reference.expert.scripted import ExpertConfig, ScriptedExpert, describe
from spr_reference.loop.runner import run_episode
from spr_reference.sim.env import EnvConfig, SimEnv, make_env

pytestmark = pytest.mark.sim


@pytest.mark.parametrize("state", [0, 7])
def test_expert_lifts_the_cube(lift_env: SimEnv, state: int) -> None:
    result = run_episode(lift_env, ScriptedExpert(lift_env), init_state=state, render=False)
    assert result.success


def test_expert_stacks_and_counts_down() -> None:
    with make_env("stack", EnvConfig(image_size=64)) as env:
        result = run_episode(env, ScriptedExpert(env, ExpertConfig(chunk_size=4)), init_state=3, render=False)
    assert result.success
    counts = [q.plan.count for q in result.queries if q.plan is not None]
    assert counts[0] == 2 and counts[-1] <= 1
    assert all(b <= a for a, b in itertools.pairwise(counts)), counts


def test_expert_solves_a_libero_spatial_task(libero_env: SimEnv) -> None:
    result = run_episode(libero_env, ScriptedExpert(libero_env), init_state=1, render=False)
    assert result.success
    assert result.steps < libero_env.task.max_steps


def test_expert_answer_is_a_valid_canonical_spr_answer(libero_env: SimEnv) -> None:
    obs = libero_env.reset(0, render=False)
    expert = ScriptedExpert(libero_env, ExpertConfig(chunk_size=3))
    expert.reset()
    plan = expert(obs, libero_env.instruction).answer
    assert isinstance(plan, Plan)
    assert plan.count == 2 and plan.subtasks is not None and len(plan.subtasks) == 2
    assert plan.subtasks[0].description == "pick up the akita black bowl"
    assert plan.subtasks[1].description == "place it on the plate"
    assert plan.trajectory is not None and 1 <= len(plan.trajectory) <= 5
    assert plan.trajectory[0] == obs.grip_pixel.grid  # starts at the gripper
    assert plan.trajectory[-1] == plan.subtasks[0].point  # ends at the next subtask's point
    assert plan.actions is not None and len(plan.actions) == 3 and len(plan.actions[0]) == 7
    assert parse_plan(format_plan(plan)) == plan


def test_text_answers_parse_back(lift_env: SimEnv) -> None:
    obs = lift_env.reset(0, render=False)
    expert = ScriptedExpert(lift_env, ExpertConfig(answer_format="text"))
    expert.reset()
    out = expert(obs, lift_env.instruction)
    assert isinstance(out.answer, str)
    assert parse_plan(out.answer).count == 2


def test_rewind_instruction_moves_the_arm_back_to_its_initial_pose(lift_env: SimEnv) -> None:
    obs = lift_env.reset(2, render=False)
    expert = ScriptedExpert(lift_env, ExpertConfig(chunk_size=4))
    expert.reset()
    start = expert.initial_position
    while obs.step < 28:  # approach and descend towards the cube
        for action in expert(obs, lift_env.instruction).actions:
            obs = lift_env.step(action)
    away = float(np.linalg.norm(obs.eef_pos - start))
    assert away > 0.1
    for _ in range(12):
        out = expert(obs, REWIND_INSTRUCTION)
        assert np.all(out.actions[:, 6] == -1.0)  # the gripper opens while rewinding
        for action in out.actions:
            obs = lift_env.step(action)
    assert float(np.linalg.norm(obs.eef_pos - start)) < 0.3 * away
    # Back on the task instruction the expert re-plans and finishes the task.
    result = run_episode(lift_env, expert, reset=False, render=False, max_steps=obs.step + 150)
    assert result.success


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("basket_1_contain_region", "basket"),
        ("akita_black_bowl_1", "akita black bowl"),
        ("living_room_table_plate_right_region", "plate right"),
        ("cubeB", "green cube"),
    ],
)
def test_describe(name: str, text: str) -> None:
    assert describe(name) == text
