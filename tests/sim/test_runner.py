"""The closed-loop runner: chunks, monitor decisions, rewinds, dropped actions, logs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from spr_reference.sim.env import Observation, SimEnv
from spr_reference.sim.expert import REWIND_INSTRUCTION, ExpertConfig, ScriptedExpert
from spr_reference.sim.runner import run_episode

pytestmark = pytest.mark.sim


@dataclass(frozen=True)
class FakeDecision:
    instruction: str
    rewinding: bool
    anomaly: str | None
    drop_queued_actions: bool


class FakeMonitor:
    """Fires an anomaly at query ``fire_at`` and rewinds for ``length`` queries."""

    def __init__(self, fire_at: int, length: int = 3) -> None:
        self.fire_at, self.length = fire_at, length
        self.answers: list[object] = []

    def reset(self, instruction: str) -> None:
        self.instruction, self.index, self.left = instruction, 0, 0
        self.answers.clear()

    def step(self, answer: object) -> FakeDecision:
        self.answers.append(answer)
        i, self.index = self.index, self.index + 1
        if i == self.fire_at:
            self.left = self.length
            return FakeDecision(REWIND_INSTRUCTION, True, "count_regression", True)
        if self.left > 0:
            self.left -= 1
            if self.left == 0:
                return FakeDecision(self.instruction, False, None, True)
            return FakeDecision(REWIND_INSTRUCTION, True, None, False)
        return FakeDecision(self.instruction, False, None, False)


def test_runner_follows_the_monitor_and_drops_the_triggering_chunk(lift_env: SimEnv) -> None:
    expert = ScriptedExpert(lift_env, ExpertConfig(chunk_size=4))
    monitor = FakeMonitor(fire_at=5)
    result = run_episode(lift_env, expert, monitor, init_state=1, render=False, max_steps=300)
    assert result.rewinds == 1
    assert [a[0] for a in result.anomalies] == [5]
    q = result.queries
    assert q[5].executed == 0 and q[5].dropped == 4  # the rewind starts: its chunk is dropped
    assert q[6].step == q[5].step  # and the next query is made at once
    assert [r.instruction for r in q[6:9]] == [REWIND_INSTRUCTION] * 3
    assert q[9].instruction == lift_env.instruction
    assert len(monitor.answers) == len(q)
    assert all(r.true_grip_pixel is not None for r in q)
    assert result.success  # the expert resumes and still lifts the cube


def test_rewind_moves_the_arm_towards_its_start(lift_env: SimEnv) -> None:
    expert = ScriptedExpert(lift_env, ExpertConfig(chunk_size=4))
    result = run_episode(
        lift_env, expert, FakeMonitor(fire_at=6, length=6), init_state=4, render=False, max_steps=300
    )
    q = result.queries
    start = q[0].true_grip_pixel
    before, after = q[6].true_grip_pixel, q[13].true_grip_pixel
    assert start is not None and before is not None and after is not None
    assert np.hypot(after.x - start.x, after.y - start.y) < 0.5 * np.hypot(
        before.x - start.x, before.y - start.y
    )


def test_runner_logs_unparseable_answers_and_respects_limits(lift_env: SimEnv) -> None:
    seen: list[Observation] = []

    def policy(obs: Observation, instruction: str) -> tuple[str, np.ndarray]:
        seen.append(obs)
        return "no plan here", np.zeros((3, 7))

    result = run_episode(lift_env, policy, init_state=0, max_steps=10, execute=2)
    assert result.steps == 10 and not result.success
    assert len(result.queries) == 5
    assert all(q.plan is None and q.parse_error for q in result.queries)
    assert all(q.executed == 2 for q in result.queries)
    assert all(o.image is not None and o.image.shape == (96, 96, 3) for o in seen)  # rendered on queries


def test_runner_rejects_malformed_chunks(lift_env: SimEnv) -> None:
    with pytest.raises(ValueError, match=r"shape \(k, 7\), actual shape: \(2, 6\)"):
        run_episode(lift_env, lambda o, i: ("x", np.zeros((2, 6))), max_steps=5)
    with pytest.raises(ValueError, match="max_steps must be >= 0, actual value: -1"):
        run_episode(lift_env, lambda o, i: ("x", np.zeros((1, 7))), max_steps=-1)
