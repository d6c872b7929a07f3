"""The whole loop before any model: expert text -> parser -> ProgressMonitor -> instruction."""

from __future__ import annotations

import pytest

from progress_monitor import REWIND_INSTRUCTION, ProgressMonitor
from spr_reference.conditions.faults import DropObject, Trigger
from spr_reference.expert.scripted import ExpertConfig, ScriptedExpert
from spr_reference.loop.runner import run_episode
from spr_reference.sim.env import EnvConfig, make_env

pytestmark = pytest.mark.sim


def test_a_drop_in_transport_triggers_a_rewind_and_the_task_still_succeeds() -> None:
    with make_env("stack", EnvConfig(image_size=64)) as env:
        expert = ScriptedExpert(env, ExpertConfig(chunk_size=8, answer_format="text"))
        result = run_episode(
            env,
            expert,
            ProgressMonitor(),
            init_state=0,
            render=False,
            max_steps=400,
            faults=[DropObject(trigger=Trigger(on="lifted"), duration=15)],
        )
    assert result.faults and result.rewinds == 1
    assert result.anomalies[0][2].detector == "count_regression"
    assert all(q.plan is not None for q in result.queries)  # every text answer parsed
    rewind = [q for q in result.queries if q.instruction == REWIND_INSTRUCTION]
    assert len(rewind) == 3
    assert result.success
