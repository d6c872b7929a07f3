"""The closed-loop runner: chunks, monitor decisions, rewinds, dropped actions, logs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from progress_monitor import REWIND_INSTRUCTION
from spr_reference.expert.scripted import ExpertConfig, ScriptedExpert
from spr_reference.loop.runner import run_episode
from spr_reference.sim.env import Observation, SimEnv

pytestmark = pytest.mark.sim


@dataclass(frozen=True)
class FakeDecision:
    instruction: str
    rewinding: bool
    anomaly: str | None
    drop_queued_actions: bool

    @property
    def rewind_started(self) -> bool:
        return self.anomaly is not None


class FakeMonitor:
    """Fires an anomaly at query ``fire_at`` and rewinds for ``length`` queries."""

    def __init__(self, fire_at: int, length: int = 3) -> None:
        self.fire_at, self.length = fire_at, length
        self.answers: list[object] = []

    def reset(self, instruction: str) -> None:
        self.instruction, self.index, self.left = instruction, 0, 0
        self.answers.clear()
        self.executed: list[object] = []

    def step(self, answer: object, *, executed_actions: object = None) -> FakeDecision:
        self.answers.append(answer)
        self.executed.append(executed_actions)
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


# --- issue 14: the core's ChunkBroker in the runner ---------------------------------------------


@dataclass(frozen=True)
class Output:
    """What a model policy returns: the answer the monitor reads, the model's own text, a chunk."""

    answer: object
    actions: np.ndarray
    text: str


def rising_policy(counts: list[int], chunk: int = 6):
    calls: list[str] = []

    def policy(obs: Observation, instruction: str) -> Output:
        from progress_monitor import Plan

        calls.append(instruction)
        n = len(calls)
        actions = np.zeros((chunk, 7))
        actions[:, 0] = 0.01 * n
        actions[:, 1] = np.arange(chunk) * 0.001
        count = counts[min(n, len(counts)) - 1]
        return Output(Plan(count=count), actions, f"model text {n}: <ACT_1> ...")

    return policy, calls


def test_the_monitor_sees_the_actions_executed_since_the_last_query(lift_env: SimEnv) -> None:
    monitor = FakeMonitor(fire_at=3, length=2)
    policy, _ = rising_policy([1] * 20)
    seen: list = []
    result = run_episode(
        lift_env, policy, monitor, init_state=0, render=False, max_steps=30, execute=2, on_query=seen.append
    )
    assert [(i.query, i.env_step) for i in seen[:5]] == [(0, 0), (1, 2), (2, 4), (3, 6), (4, 6)]
    executed = monitor.executed
    assert executed[0] == []  # nothing executed before the first query
    assert [len(e) for e in executed[1:4]] == [
        2,
        2,
        2,
    ]  # 2 of each 6-action chunk (before: the answer's chunk)
    assert len(executed[4]) == 0  # query 3 fired: its chunk was dropped and query 4 came at once
    assert result.rewinds == 1 and result.queries[3].dropped == 2


def test_reverse_replay_is_a_rewind_and_undoes_what_was_executed(lift_env: SimEnv) -> None:
    from progress_monitor import MonitorConfig, ProgressMonitor

    config = MonitorConfig(rewind={"mode": "reverse_replay", "replay_horizon": 100})
    policy, _ = rising_policy([1, 2, 2, 2, 2, 2, 2, 2])
    result = run_episode(
        lift_env, policy, ProgressMonitor(config), init_state=0, render=False, max_steps=20, execute=2
    )
    fired = next(q for q in result.queries if q.decision.rewind_started)
    assert result.rewinds == sum(q.decision.rewind_started for q in result.queries) >= 1  # before: 0
    # queries 0 and 1 executed 2 actions each: 4 recovery actions (before: the 12 planned)
    assert len(fired.decision.recovery_actions) == 4 and fired.executed == 4


def test_records_and_logs_keep_the_monitors_reading_and_the_models_text(lift_env: SimEnv, tmp_path) -> None:
    from progress_monitor import MonitorConfig, ProgressMonitor, iter_episodes
    from spr_reference.eval.episode import write_episode_log

    policy, _ = rising_policy([2, 2, 1])
    result = run_episode(
        lift_env,
        policy,
        ProgressMonitor(MonitorConfig.preset("paper")),
        init_state=0,
        render=False,
        max_steps=12,
        execute=4,
    )
    assert [q.text for q in result.queries] == [
        "model text 1: <ACT_1> ...",
        "model text 2: <ACT_1> ...",
        "model text 3: <ACT_1> ...",
    ]
    assert all(q.plan is q.decision.plan for q in result.queries)
    path = write_episode_log(tmp_path / "log.jsonl", "ep", "lift", result)
    (episode,) = iter_episodes([path])
    assert [q.answer for q in episode.queries] == [q.text for q in result.queries]
    assert [q.plan for q in episode.queries] == [q.plan for q in result.queries]


def test_plan_answers_carry_the_gripper_opening_of_their_query(lift_env: SimEnv) -> None:
    """The runner attaches the robot's finger distance at each query to a Plan answer (what the
    empty_grasp detector reads); closing on air brings the fingers together."""
    from progress_monitor import Plan

    seen: list[float] = []

    def closing(observation: Observation, instruction: str) -> tuple[Plan, np.ndarray]:
        seen.append(observation.gripper_opening)
        return Plan(count=1), np.tile([0.0, 0, 0, 0, 0, 0, 1.0], (4, 1))

    monitor = FakeMonitor(fire_at=10**6)
    run_episode(lift_env, closing, monitor, init_state=0, render=False, max_steps=40)
    openings = [answer.gripper_opening for answer in monitor.answers]
    assert openings == seen and len(openings) == 10
    assert openings[0] > 0.07 and openings[-1] < 0.005  # open at the reset, closed on nothing


def test_text_answers_reach_the_monitor_as_they_are(lift_env: SimEnv) -> None:
    from progress_monitor import Plan, format_plan

    text = format_plan(Plan(count=1))
    monitor = FakeMonitor(fire_at=10**6)
    still = np.zeros((4, 7))
    run_episode(lift_env, lambda o, i: (text, still), monitor, init_state=0, render=False, max_steps=24)
    assert monitor.answers == [text] * 6
