"""Each fault demonstrably changes the episode (against the same episode without it)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from pydantic import ValidationError

from spr_reference.conditions.faults import (
    BlockArm,
    DropObject,
    FaultSpecAdapter,
    KnockObject,
    PushArm,
    Trigger,
)
from spr_reference.expert.scripted import ExpertConfig, ScriptedExpert
from spr_reference.loop.runner import EpisodeResult, run_episode
from spr_reference.sim.env import EnvConfig, SimEnv, make_env

pytestmark = pytest.mark.sim

_STATE = 5


def _run(env: SimEnv, faults: tuple = (), **kw: object) -> EpisodeResult:
    expert = ScriptedExpert(env, ExpertConfig(chunk_size=2))
    return run_episode(env, expert, init_state=_STATE, render=False, faults=faults, max_steps=250, **kw)


@pytest.fixture(scope="module")
def nominal(lift_env: SimEnv) -> EpisodeResult:
    return _run(lift_env)


def _counts(result: EpisodeResult) -> list[int]:
    return [q.plan.count for q in result.queries if q.plan is not None and q.plan.count is not None]


def test_drop_during_transport_makes_the_count_rise() -> None:
    with make_env("stack", EnvConfig(image_size=64)) as env:
        nominal = _run(env)
        result = _run(env, (DropObject(trigger=Trigger(on="lifted"), duration=15),))
    assert result.faults and result.faults[0][0] == "drop_object"
    counts, clean = _counts(result), _counts(nominal)
    assert max(counts[counts.index(1) :]) == 2  # it had picked the cube (1 left), then 2 again
    assert 2 not in clean[clean.index(1) :]
    assert result.success and result.steps > nominal.steps + 20  # the expert picks it up again


def test_failed_grasp_delays_the_episode(lift_env: SimEnv, nominal: EpisodeResult) -> None:
    result = _run(lift_env, (DropObject(trigger=Trigger(on="grasped", delay=2), duration=25),))
    assert result.faults[0][0] == "drop_object"
    assert result.steps > nominal.steps + 15


def test_knocked_object_moves_and_the_plan_follows(lift_env: SimEnv, nominal: EpisodeResult) -> None:
    fault = KnockObject(trigger=Trigger(at_step=6), distance=0.1)
    result = _run(lift_env, (fault,))
    step = result.faults[0][1]
    before = next(q for q in result.queries if q.step <= step and q.plan is not None)
    after = next(q for q in result.queries if q.step > step and q.plan is not None)
    assert before.plan.subtasks[0].point != after.plan.subtasks[0].point  # the pick point moved
    assert result.steps != nominal.steps


def test_pushed_arm_deviates(lift_env: SimEnv) -> None:
    positions: dict[str, list[np.ndarray]] = {"nominal": [], "pushed": []}
    for key, faults in (
        ("nominal", ()),
        ("pushed", (PushArm(trigger=Trigger(at_step=5), force=80, duration=6),)),
    ):

        def hook(env: SimEnv, obs: object, action: object, key: str = key) -> None:
            positions[key].append(env.grip_pos.copy())

        _run(lift_env, faults, hooks=[hook], stop_on_success=False)
    gap = max(
        np.linalg.norm(a - b)
        for a, b in zip(positions["nominal"][:20], positions["pushed"][:20], strict=True)
    )
    assert gap > 0.02


def test_blocked_arm_stalls_its_plan(lift_env: SimEnv, nominal: EpisodeResult) -> None:
    trail: list[np.ndarray] = []
    result = _run(
        lift_env,
        (BlockArm(trigger=Trigger(at_step=4), duration=40),),
        hooks=[lambda env, obs, action: trail.append(env.grip_pos.copy())],
    )
    held = np.stack(trail[6:44])
    assert np.ptp(held, axis=0).max() < 0.002  # the hand does not move while blocked
    stalled = [q.plan.trajectory for q in result.queries if 6 <= q.step <= 40]
    assert len(set(stalled)) == 1  # the same planned trajectory again and again
    assert result.steps >= nominal.steps + 35


def test_fault_specs_are_serialisable_and_validated() -> None:
    spec = KnockObject(trigger=Trigger(on="grasped", obj="cube", delay=3), distance=0.05)
    assert FaultSpecAdapter.validate_json(spec.model_dump_json()) == spec
    with pytest.raises(ValidationError, match=re.escape("exactly one of at_step and on")):
        Trigger()
