"""The policy-loop adapters with fake policies: openpi-style, LeRobot-style and the gymnasium wrapper."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from progress_monitor import (
    REWIND_INSTRUCTION,
    Decision,
    MonitorConfig,
    Plan,
    ProgressMonitor,
    StateError,
    format_plan,
)
from progress_monitor.adapters import MonitoredLeRobotPolicy, MonitoredPolicy

TASK = "put the bowl on the plate"


def answer(count):
    return format_plan(Plan(count=count))


class FakeOpenPi:
    """Records every prompt; answers with the next count and a chunk of numbered actions."""

    def __init__(self, counts, chunk=4, dim=2):
        self.counts = list(counts)
        self.chunk = chunk
        self.dim = dim
        self.prompts = []
        self.resets = 0
        self.drops = 0

    def infer(self, obs):
        self.prompts.append(obs["prompt"])
        n = len(self.prompts)
        count = self.counts[min(n, len(self.counts)) - 1]
        return {
            "text": answer(count),
            "actions": [[float(n), float(i), *[0.0] * (self.dim - 2)] for i in range(self.chunk)],
        }

    def reset(self):
        self.resets += 1

    def drop_queued_actions(self):
        self.drops += 1


def test_prompt_is_rewritten_for_the_next_call_and_decision_added():
    policy = FakeOpenPi([1, 2, 2, 9, 9, 9, 1])
    monitored = MonitoredPolicy(policy)
    monitored.reset(TASK)
    results = [monitored.infer({"prompt": TASK, "image": None}) for _ in range(7)]
    assert policy.prompts == [
        TASK,
        TASK,
        TASK,
        REWIND_INSTRUCTION,
        REWIND_INSTRUCTION,
        REWIND_INSTRUCTION,
        TASK,
    ]
    decisions = [r["progress_monitor"] for r in results]
    assert all(isinstance(d, Decision) for d in decisions)
    assert decisions[2].rewind_started and decisions[5].rewind_ended
    assert results[0]["text"] == answer(1) and "actions" in results[0]  # the policy's result is kept
    assert policy.drops == 2  # the instruction changed twice: the policy's own queue was flushed
    assert monitored.decision is decisions[-1]


def test_reset_passes_through_and_takes_the_task_from_the_observation():
    policy = FakeOpenPi([1, 2, 2])
    monitored = MonitoredPolicy(policy)
    for _ in range(3):
        monitored.infer({"prompt": TASK})
    assert monitored.monitor.rewinding
    monitored.reset()
    assert policy.resets == 1 and monitored.decision is None
    monitored.infer({"prompt": "another task"})
    assert monitored.monitor.instruction == "another task" and policy.prompts[-1] == "another task"


def test_plain_callable_answer_function_and_custom_keys():
    calls = []

    def policy(obs):
        calls.append(obs["instruction"])
        return {"out": {"plan": Plan(count=len(calls))}}

    monitored = MonitoredPolicy(
        policy,
        ProgressMonitor(MonitorConfig(count={"window": 2, "confirm": 1})),
        answer=lambda result: result["out"]["plan"],
        prompt_key="instruction",
        decision_key="pm",
    )
    monitored.reset(TASK)
    first, second = monitored({"instruction": TASK}), monitored({"instruction": TASK})
    assert first["pm"].subtask_count == 1 and second["pm"].anomaly is not None
    assert calls == [TASK, TASK]


@pytest.mark.parametrize(
    ("make", "exc", "message"),
    [
        (
            lambda: MonitoredPolicy(3),
            TypeError,
            "policy must have infer(obs) or be callable, actual type: int",
        ),
        (
            lambda: MonitoredPolicy(FakeOpenPi([1]), action_horizon=0),
            ValueError,
            "action_horizon must be an integer >= 1 or None, actual value: 0",
        ),
    ],
)
def test_bad_construction(make, exc, message):
    with pytest.raises(exc, match=re.escape(message)):
        make()


def test_bad_calls():
    monitored = MonitoredPolicy(lambda obs: ["not", "a", "dict"])
    with pytest.raises(
        StateError,
        match=re.escape(
            "MonitoredPolicy needs the task instruction: call reset(instruction) or put it in obs['prompt']"
        ),
    ):
        monitored.infer({})
    monitored.reset(TASK)
    with pytest.raises(TypeError, match=re.escape("the policy must return a dict, actual type: list")):
        monitored.infer({})
    numeric = MonitoredPolicy(lambda obs: {"text": 3})
    numeric.reset(TASK)
    with pytest.raises(
        TypeError, match=re.escape("the answer must be a str, a Plan or None, actual type: int")
    ):
        numeric.infer({})


def test_a_bad_answer_never_stops_the_loop():
    monitored = MonitoredPolicy(lambda obs: {"text": "garbage"})
    monitored.reset(TASK)
    result = monitored.infer({})
    assert (
        result["progress_monitor"].parse_error is not None and result["progress_monitor"].instruction == TASK
    )


def test_broker_serves_one_action_at_a_time_and_drops_the_chunk_when_a_rewind_starts():
    policy = FakeOpenPi([1, 2, 2, 9, 9, 9, 1], chunk=4)
    monitored = MonitoredPolicy(policy, action_horizon=2)
    monitored.reset(TASK)
    actions = [monitored.infer({"prompt": TASK})["actions"] for _ in range(8)]
    # queries 1 and 2 give two actions each; query 3 fires: its chunk is dropped and query 4 comes at once,
    # under the rewind instruction
    assert actions[:6] == [[1.0, 0.0], [1.0, 1.0], [2.0, 0.0], [2.0, 1.0], [4.0, 0.0], [4.0, 1.0]]
    assert policy.prompts[:4] == [TASK, TASK, TASK, REWIND_INSTRUCTION]
    assert monitored.queued_actions == 0
    monitored.infer({"prompt": TASK})
    assert monitored.queued_actions == 1
    monitored.drop_queued_actions()
    assert monitored.queued_actions == 0


def test_broker_queues_recovery_actions_in_reverse_replay_mode():
    config = MonitorConfig(rewind={"mode": "reverse_replay", "replay_horizon": 3})
    policy = FakeOpenPi([1, 2, 2, 2], chunk=2, dim=7)
    monitored = MonitoredPolicy(policy, ProgressMonitor(config), action_horizon=2)
    monitored.reset(TASK)
    out = [monitored.infer({"prompt": TASK}) for _ in range(6)]
    decision = out[4]["progress_monitor"]
    assert decision.rewind_started and decision.recovery_actions is not None
    # the executed actions, reversed and negated, replace the firing query's chunk
    assert [o["actions"] for o in out[4:6]] == [tuple(a) for a in decision.recovery_actions[:2]]
    assert policy.prompts == [TASK, TASK, TASK]


class FakeConfig:
    n_action_steps = 2


class FakeLeRobot:
    """predict_action_chunk returns (batch=1, steps=3, dim=2) nested lists; sets last_answer."""

    def __init__(self, counts):
        self.counts = list(counts)
        self.tasks = []
        self.resets = 0
        self.config = FakeConfig()
        self.device = "cpu"

    def predict_action_chunk(self, batch):
        self.tasks.append(batch["task"])
        n = len(self.tasks)
        self.last_answer = answer(self.counts[min(n, len(self.counts)) - 1])
        return [[[float(n), float(i)] for i in range(3)]]

    def select_action(self, batch):  # never used by the wrapper: it keeps its own queue
        raise AssertionError("the wrapper must not call the policy's select_action")

    def reset(self):
        self.resets += 1


def test_lerobot_select_action_rewrites_the_task_and_requeries_on_rewind():
    policy = FakeLeRobot([1, 2, 2, 9, 9, 9, 1])
    monitored = MonitoredLeRobotPolicy(policy)
    monitored.reset()
    actions = [monitored.select_action({"task": [TASK], "observation.state": None}) for _ in range(6)]
    assert policy.resets == 1 and monitored.n_action_steps == 2  # from policy.config
    assert policy.tasks[:4] == [[TASK], [TASK], [TASK], [REWIND_INSTRUCTION]]
    assert actions == [[[1.0, 0.0]], [[1.0, 1.0]], [[2.0, 0.0]], [[2.0, 1.0]], [[4.0, 0.0]], [[4.0, 1.0]]]
    assert monitored.decision.rewinding
    assert monitored.device == "cpu"  # other attributes pass through


def test_lerobot_predict_action_chunk_and_string_task():
    policy = FakeLeRobot([1, 2, 2])
    monitored = MonitoredLeRobotPolicy(policy, n_action_steps=1)
    monitored.reset(TASK)
    for _ in range(3):
        chunk = monitored.predict_action_chunk({"task": TASK})
    assert chunk == [[[3.0, 0.0], [3.0, 1.0], [3.0, 2.0]]]
    assert monitored.decision.rewind_started and monitored.queued_actions == 0
    assert monitored.predict_action_chunk({"task": TASK}) and policy.tasks[-1] == REWIND_INSTRUCTION


def test_lerobot_answer_function_and_tensor_like_chunks():
    np = pytest.importorskip("numpy")

    class Tensorish(FakeLeRobot):
        def predict_action_chunk(self, batch):
            super().predict_action_chunk(batch)
            return np.zeros((1, 4, 7))

    monitored = MonitoredLeRobotPolicy(
        Tensorish([1]), answer=lambda policy, chunk: Plan(count=chunk.shape[1])
    )
    action = monitored.select_action({"task": [TASK]})
    assert action.shape == (1, 7) and monitored.decision.subtask_count == 4 and monitored.queued_actions == 1


@pytest.mark.parametrize(
    ("batch", "exc", "message"),
    [
        (
            {"task": ["a", "b"]},
            ValueError,
            "the action chunk holds 1 environments but batch['task'] names 2: give one task per environment",
        ),
        (
            {},
            StateError,
            "MonitoredLeRobotPolicy needs the task: call reset(instruction) or put it in batch['task']",
        ),
    ],
)
def test_lerobot_bad_batches(batch, exc, message):
    with pytest.raises(exc, match=re.escape(message)):
        MonitoredLeRobotPolicy(FakeLeRobot([1])).select_action(batch)


def test_lerobot_needs_predict_action_chunk():
    with pytest.raises(
        TypeError, match=re.escape("policy must have predict_action_chunk(batch), actual type: object")
    ):
        MonitoredLeRobotPolicy(object())


def test_adapters_import_without_gymnasium_and_the_wrapper_says_what_to_install():
    code = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {'gymnasium', 'numpy', 'torch', 'lerobot', 'matplotlib'}:
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import progress_monitor.adapters as a
import progress_monitor.offline, progress_monitor.cli
try:
    a.ProgressMonitorWrapper
except ImportError as err:
    print(err)
"""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert (
        result.stdout.strip() == "ProgressMonitorWrapper needs gymnasium: "
        'pip install -e ".[gym]" (from a progress-monitor clone)'
    )


class TestGymWrapper:
    @pytest.fixture
    def env(self):
        gymnasium = pytest.importorskip("gymnasium")
        from progress_monitor.adapters import ProgressMonitorWrapper

        return ProgressMonitorWrapper(gymnasium.make("CartPole-v1"))

    def test_decision_is_in_info(self, env):
        _, info = env.reset(seed=0, options={"instruction": TASK})
        assert info["progress_monitor"] == {
            "instruction": TASK,
            "rewinding": False,
            "drop_queued_actions": False,
            "rewind_started": False,
            "decision": None,
        }
        for count in (1, 2, 2):
            env.observe(answer(count))
            _, _, _, _, info = env.step(0)
        report = info["progress_monitor"]
        assert report["instruction"] == REWIND_INSTRUCTION and report["rewinding"]
        assert (
            report["drop_queued_actions"] and report["decision"]["anomaly"]["detector"] == "count_regression"
        )
        assert report["rewind_started"]
        _, _, _, _, info = env.step(1)
        assert not info["progress_monitor"]["drop_queued_actions"]  # only on the first step after
        assert info["progress_monitor"]["decision"]["step"] == 2

    def test_answer_can_travel_with_the_action(self, env):
        env.reset(seed=0, options={"instruction": TASK})
        _, _, _, _, info = env.step({"action": 0, "answer": answer(3)})
        assert info["progress_monitor"]["decision"]["subtask_count"] == 3 and env.decision.subtask_count == 3

    def test_order_and_instruction_are_checked(self, env):
        with pytest.raises(
            StateError, match=re.escape("ProgressMonitorWrapper.observe() called before reset()")
        ):
            env.observe(None)
        with pytest.raises(StateError, match=re.escape("ProgressMonitorWrapper needs the task instruction")):
            env.reset(seed=0)


def test_on_query_sees_every_query_including_the_dropped_chunk():
    seen = []
    policy = FakeOpenPi([1, 2, 2, 9, 9, 9, 1])
    monitored = MonitoredPolicy(policy, action_horizon=2, on_query=seen.append)
    monitored.reset(TASK)
    for _ in range(6):
        monitored.infer({"prompt": TASK})
    decisions = [info.decision for info in seen]
    assert [d.step for d in decisions] == [0, 1, 2, 3] and decisions[2].rewind_started
    assert monitored.queries == 4 and seen[2].result["text"] == answer(2) and seen[2].answer == answer(2)
    assert [(i.episode_id, i.query, i.env_step) for i in seen] == [
        ("0", 0, 0),
        ("0", 1, 2),
        ("0", 2, 4),
        ("0", 3, 4),
    ]
    assert [(i.planned, i.dropped) for i in seen] == [(2, 0), (2, 0), (0, 2), (2, 0)]


def test_lerobot_on_query():
    seen = []
    monitored = MonitoredLeRobotPolicy(FakeLeRobot([1, 2, 2]), on_query=seen.append)
    for _ in range(6):
        monitored.select_action({"task": [TASK]})
    assert [(i.answer, i.decision.step) for i in seen] == [
        (answer(1), 0),
        (answer(2), 1),
        (answer(2), 2),
        (answer(2), 3),
    ]
    assert [(i.episode_id, i.query, i.env_step, i.env) for i in seen] == [
        ("0", 0, 0, 0),
        ("0", 1, 2, 0),
        ("0", 2, 4, 0),
        ("0", 3, 4, 0),
    ]


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("openpi_style_policy.py", "13 model queries logged"),
        ("lerobot_style_policy.py", "trajectory_stagnation fired"),
        ("gym_wrapper.py", "count_regression fired"),
    ],
)
def test_examples_run(name, expected):
    if name == "gym_wrapper.py":
        pytest.importorskip("gymnasium")
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / name)], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    assert expected in result.stdout


def test_recovery_actions_are_not_recorded_as_executed():
    config = MonitorConfig(rewind={"mode": "reverse_replay", "replay_horizon": 8})
    policy = FakeOpenPi([1, 2, 2, 2, 2, 2, 2], chunk=2, dim=7)
    seen = []
    monitored = MonitoredPolicy(policy, ProgressMonitor(config), action_horizon=2, on_query=seen.append)
    monitored.reset(TASK)
    for _ in range(8):
        monitored.infer({"prompt": TASK})
    first = seen[2].decision
    assert first.rewind_started
    # the 4 actions executed before the firing query (queries 1 and 2), reversed: x = 2, 2, 1, 1
    assert [a[0] for a in first.recovery_actions] == [-2.0, -2.0, -1.0, -1.0]
    assert monitored.monitor.replay is not None and len(monitored.monitor.replay) == 0
