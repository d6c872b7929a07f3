"""The one chunk broker and the adapters built on it (issue 14, items 9-14), with fake policies."""

from __future__ import annotations

import re
import warnings

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import (
    REWIND_INSTRUCTION,
    ChunkBroker,
    MonitorConfig,
    MonitoredLeRobotPolicy,
    MonitoredPolicy,
    Plan,
    ProgressMonitor,
    QueryInfo,
    StateError,
    format_plan,
)
from progress_monitor._broker import slice_tree

TASK = "put the bowl on the plate"
OTHER = "open the drawer"
REPLAY = MonitorConfig(rewind={"mode": "reverse_replay", "replay_horizon": 100})


def text(count):
    return format_plan(Plan(count=count))


class Counts:
    """An openpi-style policy: the next count of ``counts`` and a chunk of numbered 7-D actions."""

    def __init__(self, counts, chunk=6, extra=None):
        self.counts, self.chunk, self.extra = list(counts), chunk, extra or (lambda n, k: {})
        self.prompts, self.resets = [], 0

    def infer(self, obs):
        self.prompts.append(obs["prompt"])
        n = len(self.prompts)
        count = self.counts[min(n, len(self.counts)) - 1]
        actions = [[float(n), float(i), 0.0, 0.0, 0.0, 0.0, 1.0] for i in range(self.chunk)]
        return {"text": text(count), "actions": actions, **self.extra(n, self.chunk)}

    def reset(self):
        self.resets += 1

    def get_server_metadata(self):
        return {"server": "fake"}


# --- item 9: one broker; the executed actions; every array sliced; rewinds counted once ----------


def test_reverse_replay_undoes_the_actions_served_not_the_chunks_planned():
    policy = Counts([1, 2, 2], chunk=6)  # each query plans 6 actions; 2 are executed
    monitored = MonitoredPolicy(policy, ProgressMonitor(REPLAY), action_horizon=2)
    monitored.reset(TASK)
    out = [monitored.infer({"prompt": TASK}) for _ in range(8)]
    decision = out[4]["progress_monitor"]
    assert decision.rewind_started and monitored.broker.rewinds == 1
    # the 4 actions served by queries 1 and 2, newest first, translation negated (before: all 12 planned)
    assert [(a[0], a[1]) for a in decision.recovery_actions] == [
        (-2.0, -1.0),
        (-2.0, -0.0),
        (-1.0, -1.0),
        (-1.0, -0.0),
    ]
    assert [o["actions"] for o in out[4:8]] == list(decision.recovery_actions)


def test_the_lerobot_adapter_passes_the_executed_actions_too():
    policy = FakeLeRobot([1, 2, 2], steps=6)
    monitored = MonitoredLeRobotPolicy(policy, ProgressMonitor(REPLAY), n_action_steps=2)
    for _ in range(5):
        monitored.select_action({"task": [TASK]})
    decision = monitored.decision
    assert decision.rewind_started and len(decision.recovery_actions) == 4  # before: 12


def test_every_array_of_the_result_is_sliced():
    np = pytest.importorskip("numpy")

    def extra(n, k):
        return {
            "state": np.arange(k * 3).reshape(k, 3),
            "meta": {"value": np.arange(k)},
            "image": np.zeros(9),
        }

    policy = Counts([1], chunk=4, extra=extra)
    monitored = MonitoredPolicy(policy, action_horizon=3)
    monitored.reset(TASK)
    served = [monitored.infer({"prompt": TASK}) for _ in range(3)]
    assert [list(s["state"]) for s in served] == [[0, 1, 2], [3, 4, 5], [6, 7, 8]]
    assert [int(s["meta"]["value"]) for s in served] == [0, 1, 2]
    assert all(s["image"].shape == (9,) for s in served)  # not of the chunk's length: kept whole
    assert served[2]["text"] == text(1) and served[2]["actions"][1] == 2.0


@pytest.mark.parametrize(
    ("tree", "index", "expected"),
    [
        ({"a": [1, 2]}, 0, {"a": [1, 2]}),  # lists are structure, not arrays
        ((1, "x"), 0, (1, "x")),
        ("text", 0, "text"),
    ],
)
def test_slice_tree_leaves_non_arrays(tree, index, expected):
    assert slice_tree(tree, index, 2) == expected


@settings(max_examples=80, deadline=None)
@given(
    st.lists(st.integers(0, 4), min_size=1, max_size=30),
    st.integers(1, 5),
    st.integers(1, 6),
    st.sampled_from(["instruction", "reverse_replay"]),
)
def test_broker_invariants(counts, horizon, chunk, mode):
    """Served actions are the first ``horizon`` of each kept chunk, the monitor sees exactly the
    served actions, and rewinds are counted once each."""
    config = MonitorConfig(count={"window": 3}, rewind={"mode": mode, "replay_horizon": 5})
    seen: list[QueryInfo] = []
    monitor = ProgressMonitor(config)
    recorded: list[object] = []
    step = monitor.step

    def spy(answer, *, executed_actions=None):
        recorded.append(None if executed_actions is None else [list(a) for a in executed_actions])
        return step(answer, executed_actions=executed_actions)

    monitor.step = spy  # type: ignore[method-assign]
    broker = ChunkBroker(monitor, action_horizon=horizon, on_query=seen.append)
    broker.reset(TASK)
    served = []
    for count in counts:
        while broker.needs_query:
            q = broker.queries
            broker.receive(text(count), [[float(q), float(i)] + [0.0] * 5 for i in range(chunk)])
        served.append(broker.next())
    assert broker.rewinds == sum(bool(i.decision.rewind_started) for i in seen)
    assert all(s.index < horizon for s in served if not s.recovery)
    executed_between = [
        [list(s.action) for s in served if s.query == q and not s.recovery] for q in range(len(seen))
    ]
    for q, got in enumerate(recorded[1:], 1):
        assert got == executed_between[q - 1]
    assert [i.query for i in seen] == list(range(len(seen)))


def test_an_empty_chunk_is_an_error_not_an_endless_loop():
    broker = ChunkBroker(ProgressMonitor(), action_horizon=2)
    broker.reset(TASK)
    with pytest.raises(ValueError, match=re.escape("the policy returned an empty action chunk")):
        broker.receive(text(1), [])
    with pytest.raises(StateError, match=re.escape("ChunkBroker.next() called with no queued action")):
        broker.next()


# --- item 10: a mistyped answer key ------------------------------------------------------------


def test_a_mistyped_answer_key_warns_once_then_raises():
    monitored = MonitoredPolicy(Counts([1]), answer="txt", missing_answer_limit=3)
    monitored.reset(TASK)
    with pytest.warns(RuntimeWarning, match=re.escape("MonitoredPolicy: no answer under result key 'txt'")):
        monitored.infer({"prompt": TASK})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once only
        monitored.infer({"prompt": TASK})
        message = (
            "MonitoredPolicy: no answer under result key 'txt' in 3 queries in a row; there are: "
            "['actions', 'text']; pass answer= naming where the model's text is"
        )
        with pytest.raises(StateError, match=re.escape(message)):
            monitored.infer({"prompt": TASK})


def test_a_key_holding_none_is_a_failed_query_not_a_typo():
    monitored = MonitoredPolicy(lambda obs: {"text": None, "actions": [[0.0]]}, missing_answer_limit=1)
    monitored.reset(TASK)
    for _ in range(3):
        assert monitored.infer({})["progress_monitor"].parse_error == "no answer"


def test_a_mistyped_lerobot_attribute_raises():
    monitored = MonitoredLeRobotPolicy(FakeLeRobot([1]), answer="last_answr", missing_answer_limit=2)
    message = "MonitoredLeRobotPolicy: no answer under policy attribute 'last_answr' in 2 queries in a row"
    with pytest.warns(RuntimeWarning, match=re.escape("no answer under policy attribute 'last_answr'")):
        monitored.predict_action_chunk({"task": [TASK]})
    with pytest.raises(StateError, match=re.escape(message)):
        monitored.predict_action_chunk({"task": [TASK]})


# --- item 11: a new prompt is a new episode; other members pass through ----------------------


def test_a_new_prompt_starts_a_new_episode_as_openpis_libero_loop_needs():
    # openpi's examples/libero/main.py sends the prompt with every infer and never calls reset.
    policy = Counts([2, 2, 1, 1])
    seen = []
    monitored = MonitoredPolicy(policy, on_query=seen.append)
    for _ in range(4):
        monitored.infer({"prompt": TASK})
    decision = monitored.infer({"prompt": OTHER})["progress_monitor"]
    assert decision.step == 0 and decision.instruction == OTHER and not decision.rewinding
    assert policy.resets == 1 and policy.prompts[-1] == OTHER
    assert [i.episode_id for i in seen] == ["0"] * 4 + ["1"]


def test_the_monitors_own_instruction_as_prompt_is_not_a_new_episode():
    policy = Counts([1, 2, 2, 2, 2])
    monitored = MonitoredPolicy(policy)
    monitored.reset(TASK)
    instruction = TASK
    for _ in range(5):
        instruction = monitored.infer({"prompt": instruction})["progress_monitor"].instruction
    assert policy.resets == 1 and monitored.decision.step == 4  # one episode


def test_a_new_prompt_can_raise_instead():
    monitored = MonitoredPolicy(Counts([1]), on_new_prompt="raise")
    monitored.infer({"prompt": TASK})
    message = (
        f"MonitoredPolicy: the prompt changed from {TASK!r} to {OTHER!r} mid-episode; call reset() "
        "between episodes, or pass on_new_prompt='reset'"
    )
    with pytest.raises(StateError, match=re.escape(message)):
        monitored.infer({"prompt": OTHER})


def test_other_members_pass_through():
    monitored = MonitoredPolicy(Counts([1]))
    assert monitored.get_server_metadata() == {"server": "fake"}
    with pytest.raises(AttributeError):
        monitored.no_such_member  # noqa: B018


# --- item 12: LeRobot chaining, batched environments; the vector gym wrapper -----------------


class FakeLeRobot:
    """(batch, steps, 7) nested-list chunks; ``last_answer`` is a list of one answer per env."""

    def __init__(self, counts, steps=3, envs=1):
        self.counts = [list(c) for c in counts] if envs > 1 else [list(counts)]
        self.steps, self.envs, self.tasks = steps, envs, []
        self.resets = 0
        self.device = "cpu"

    def predict_action_chunk(self, batch):
        self.tasks.append(batch["task"])
        n = len(self.tasks)
        answers = [text(c[min(n, len(c)) - 1]) for c in self.counts]
        self.last_answer = answers if self.envs > 1 else answers[0]
        return [
            [[float(n), float(i), float(e), 0.0, 0.0, 0.0, 1.0] for i in range(self.steps)]
            for e in range(self.envs)
        ]

    def reset(self):
        self.resets += 1

    def eval(self):
        return self

    def to(self, device):
        self.device = device
        return self


def test_eval_and_to_return_the_wrapper():
    monitored = MonitoredLeRobotPolicy(FakeLeRobot([1]))
    assert monitored.eval() is monitored
    assert monitored.to("cuda") is monitored and monitored.device == "cuda"


def test_one_monitor_per_environment_of_the_batch():
    policy = FakeLeRobot([[1, 2, 2, 2, 2, 2], [1, 1, 1, 1, 1, 1]], steps=2, envs=2)
    monitored = MonitoredLeRobotPolicy(policy, n_action_steps=2)
    actions = [monitored.select_action({"task": [TASK, OTHER]}) for _ in range(6)]
    assert policy.tasks[:4] == [[TASK, OTHER]] * 3 + [[REWIND_INSTRUCTION, OTHER]]
    first, second = monitored.decisions
    assert first.rewinding and not second.rewinding and len(monitored.monitors) == 2
    # env 0 re-queried at once at the rewind; env 1 kept its queue: they are out of phase
    assert [a[0][0] for a in actions] == [1.0, 1.0, 2.0, 2.0, 4.0, 4.0]
    assert [a[1][0] for a in actions] == [1.0, 1.0, 2.0, 2.0, 3.0, 3.0]
    assert [a[1][2] for a in actions] == [1.0] * 6  # each row is its own environment's


def test_a_batched_answer_must_be_one_per_environment():
    class Single(FakeLeRobot):
        def predict_action_chunk(self, batch):
            chunk = super().predict_action_chunk(batch)
            self.last_answer = text(1)
            return chunk

    monitored = MonitoredLeRobotPolicy(Single([[1], [1]], envs=2))
    with pytest.raises(
        ValueError, match=re.escape("with 2 environments the answer must be a list of 2 answers")
    ):
        monitored.select_action({"task": [TASK, OTHER]})


def test_a_changed_task_in_one_environment_is_a_new_episode_there():
    policy = FakeLeRobot([[1, 1, 1, 1], [1, 1, 1, 1]], steps=1, envs=2)
    monitored = MonitoredLeRobotPolicy(policy, n_action_steps=1)
    for _ in range(2):
        monitored.select_action({"task": [TASK, OTHER]})
    monitored.select_action({"task": [TASK, "close the drawer"]})
    assert [d.step for d in monitored.decisions] == [2, 0]
    assert monitored.brokers[1].task == "close the drawer"


def test_the_vector_gym_wrapper_keeps_one_monitor_per_env():
    gymnasium = pytest.importorskip("gymnasium")
    from progress_monitor.adapters import ProgressMonitorVectorWrapper

    seen = []
    envs = gymnasium.make_vec("CartPole-v1", num_envs=2, vectorization_mode="sync")
    env = ProgressMonitorVectorWrapper(envs, instruction=[TASK, OTHER], on_query=seen.append)
    _, info = env.reset(seed=0)
    assert [r["instruction"] for r in info["progress_monitor"]] == [TASK, OTHER]
    for count in (1, 2, 2):
        _, _, _, _, info = env.step({"action": [0, 0], "answer": [text(count), text(1)]})
    reports = info["progress_monitor"]
    assert reports[0]["rewind_started"] and reports[0]["instruction"] == REWIND_INSTRUCTION
    assert not reports[1]["rewinding"] and reports[1]["instruction"] == OTHER
    assert {(i.env, i.query, i.env_step) for i in seen} >= {(0, 2, 2), (1, 2, 2)}
    with pytest.raises(
        ValueError, match=re.escape("observe() needs one answer per observed environment (2)")
    ):
        env.observe([text(1)])


# --- items 13-14: the plan the monitor read; one on_query signature ---------------------------


def test_every_adapter_calls_on_query_with_a_query_info():
    gymnasium = pytest.importorskip("gymnasium")
    from progress_monitor.adapters import ProgressMonitorWrapper

    seen: dict[str, list[QueryInfo]] = {"openpi": [], "lerobot": [], "gym": []}
    openpi = MonitoredPolicy(Counts([1, 1]), action_horizon=3, on_query=seen["openpi"].append)
    openpi.reset(TASK, episode_id="ep-7")
    for _ in range(4):
        openpi.infer({"prompt": TASK})
    lerobot = MonitoredLeRobotPolicy(
        FakeLeRobot([1, 1], steps=3), n_action_steps=3, on_query=seen["lerobot"].append
    )
    for _ in range(4):
        lerobot.select_action({"task": [TASK]})
    gym = ProgressMonitorWrapper(gymnasium.make("CartPole-v1"), instruction=TASK, on_query=seen["gym"].append)
    gym.reset(seed=0)
    for _ in range(4):
        if gym._steps % 3 == 0:
            gym.observe(text(1))
        gym.step(0)
    for name, infos in seen.items():
        assert all(isinstance(i, QueryInfo) for i in infos), name
        assert [(i.query, i.env_step, i.task) for i in infos] == [(0, 0, TASK), (1, 3, TASK)], name
        assert all(i.decision.plan == Plan(count=1) for i in infos), name
    assert {i.episode_id for i in seen["openpi"]} == {"ep-7"}


def test_the_log_writer_takes_query_infos(tmp_path):
    from progress_monitor import RolloutLogWriter, iter_episodes

    path = tmp_path / "log.jsonl"
    with RolloutLogWriter(path) as log:
        monitored = MonitoredPolicy(Counts([1, 2, 2, 2]), action_horizon=2, on_query=log.log_query)
        monitored.reset(TASK, episode_id="ep0")
        for _ in range(6):
            monitored.infer({"prompt": TASK})
        log.end_episode("ep0", success=False, length=6)
    (episode,) = iter_episodes([path])
    assert [q.env_step for q in episode.queries] == [0, 2, 4, 4]
    assert [q.plan.count for q in episode.queries] == [1, 2, 2, 2]
    assert [q.rewinding for q in episode.queries] == [False, False, False, True]
