"""RewindScheduler and ReverseReplay."""

from __future__ import annotations

import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from progress_monitor import (
    GRIPPER_INDEX,
    GRIPPER_OPEN,
    REWIND_INSTRUCTION,
    ConfigError,
    ReverseReplay,
    RewindScheduler,
    StateError,
    reverse_motion,
)

TASK = "put the bowl on the plate"


def test_rewind_lasts_exactly_steps_queries():
    s = RewindScheduler(steps=3)
    s.reset(TASK)
    s.start()
    instructions = [s.instruction]
    ended = []
    for _ in range(4):
        ended.append(s.advance())
        instructions.append(s.instruction)
    assert instructions == [REWIND_INSTRUCTION] * 3 + [TASK, TASK]
    assert ended == [False, False, True, False]
    assert s.rewinds == 1


@pytest.mark.parametrize(
    ("cooldown", "max_rewinds", "advances", "blocked"),
    [
        (0, None, 0, None),
        (2, None, 0, "cooldown"),
        (2, None, 1, "cooldown"),
        (2, None, 2, None),
        (0, 1, 5, "max_rewinds"),
    ],
)
def test_cooldown_and_limit(cooldown, max_rewinds, advances, blocked):
    s = RewindScheduler(steps=1, cooldown=cooldown, max_rewinds=max_rewinds)
    s.reset(TASK)
    s.start()
    assert s.blocked_by() == "rewinding"
    s.advance()  # the rewind query
    for _ in range(advances):
        s.advance()
    assert s.blocked_by() == blocked


def test_max_rewinds_zero_never_starts():
    s = RewindScheduler(max_rewinds=0)
    s.reset(TASK)
    assert not s.can_start()
    with pytest.raises(StateError, match=re.escape("cannot start a rewind now: max_rewinds")):
        s.start()


def test_scheduler_needs_reset():
    s = RewindScheduler()
    with pytest.raises(StateError, match=re.escape("RewindScheduler used before reset(instruction)")):
        _ = s.instruction


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"steps": 0}, "steps: must be an integer >= 1, actual value: 0"),
        ({"cooldown": -1}, "cooldown: must be an integer >= 0, actual value: -1"),
        ({"max_rewinds": -2}, "max_rewinds: must be an integer >= 0, actual value: -2"),
        ({"instruction": "  "}, "instruction: must be a non-empty string, actual value: '  '"),
    ],
)
def test_scheduler_bad_parameters(kwargs, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        RewindScheduler(**kwargs)


@given(
    st.integers(1, 6),
    st.integers(0, 4),
    st.one_of(st.none(), st.integers(0, 4)),
    st.lists(st.booleans(), max_size=60),
)
def test_scheduler_invariants(steps, cooldown, max_rewinds, triggers):
    """Whatever the trigger pattern: each rewind lasts exactly `steps`, the limit holds, the
    original instruction returns."""
    s = RewindScheduler(steps=steps, cooldown=cooldown, max_rewinds=max_rewinds)
    s.reset(TASK)
    run = 0
    for want in triggers:
        if s.active:
            s.advance()
            run += 1
            if not s.active:
                assert run == steps
                assert s.instruction == TASK
        elif want and s.can_start():
            s.start()
            run = 0
            assert s.instruction == REWIND_INSTRUCTION
        else:
            s.advance()
        assert max_rewinds is None or s.rewinds <= max_rewinds


def test_scheduler_state_round_trip():
    s = RewindScheduler(steps=3, cooldown=2)
    s.reset(TASK)
    s.start()
    s.advance()
    t = RewindScheduler(steps=3, cooldown=2)
    t.load_state_dict(s.state_dict())
    assert (t.instruction, t.remaining, t.rewinds) == (s.instruction, s.remaining, s.rewinds)
    with pytest.raises(StateError, match="bad saved state"):
        t.load_state_dict({"original": TASK})


# --- ReverseReplay ---------------------------------------------------------------------------


def act(x, g=-1.0):
    return (x, 2 * x, -x, 0.1, 0.0, -0.1, g)


@pytest.mark.parametrize(
    ("gripper", "expected_grips"),
    [("hold", [1.0, 1.0, 1.0]), ("reverse", [1.0, -1.0, -1.0]), ("open", [-1.0, -1.0, -1.0])],
)
def test_reverse_replay_negates_and_reverses(gripper, expected_grips):
    replay = ReverseReplay(horizon=3, gripper=gripper)
    replay.record([act(0.1), act(0.2), act(0.3, g=1.0)])
    out = replay.recovery_actions()
    assert [a[0] for a in out] == [-0.3, -0.2, -0.1]
    assert out[0][:6] == (-0.3, -0.6, 0.3, -0.1, -0.0, 0.1)
    assert [a[6] for a in out] == expected_grips


def test_reverse_replay_keeps_only_the_horizon():
    replay = ReverseReplay(horizon=2)
    replay.record([act(0.1), act(0.2), act(0.3)])
    assert [a[0] for a in replay.recovery_actions()] == [-0.3, -0.2]
    replay.reset()
    assert replay.recovery_actions() == ()


@pytest.mark.parametrize(
    ("kwargs", "actions", "message"),
    [
        ({}, [(0.1, 0.2)], "actions[0]: must have at least 7 dimensions, actual value: (0.1, 0.2)"),
        ({}, [(float("nan"),) * 7], "actions[0]: must be finite"),
    ],
)
def test_reverse_replay_bad_actions(kwargs, actions, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        ReverseReplay(**kwargs).record(actions)


def test_reverse_replay_bad_parameters():
    with pytest.raises(
        ConfigError, match=re.escape("gripper: must be one of hold, reverse, open, actual value: 'x'")
    ):
        ReverseReplay(gripper="x")
    with pytest.raises(
        ConfigError, match=re.escape("gripper_index: must not also be in negate, actual value: 0")
    ):
        ReverseReplay(gripper_index=0)


@given(st.lists(st.tuples(*[st.floats(-1, 1)] * 7), max_size=30), st.integers(1, 10))
def test_replay_twice_returns_to_start(actions, horizon):
    """Executing the recovery after the recorded actions cancels the last `horizon` deltas."""
    replay = ReverseReplay(horizon=horizon)
    replay.record(actions)
    recovery = replay.recovery_actions()
    kept = actions[-horizon:]
    assert len(recovery) == len(kept)
    for dim in range(6):
        total = sum(a[dim] for a in kept) + sum(r[dim] for r in recovery)
        assert abs(total) < 1e-9


@pytest.mark.parametrize(
    ("cooldown", "max_rewinds", "replays", "blocked"),
    [
        (0, None, 1, None),  # no cooldown: the next recovery may start at once
        (2, None, 1, "cooldown"),  # the cooldown starts at once: the replay takes no query
        (0, 1, 1, "max_rewinds"),  # a replay counts against max_rewinds, exactly full
        (0, 2, 1, None),  # one short of the limit
    ],
)
def test_start_replay_counts_a_recovery_without_changing_the_instruction(
    cooldown, max_rewinds, replays, blocked
):
    s = RewindScheduler(steps=3, cooldown=cooldown, max_rewinds=max_rewinds)
    s.reset("lift the cube")
    for _ in range(replays):
        s.start_replay()
    assert (s.active, s.remaining, s.rewinds, s.instruction) == (False, 0, replays, "lift the cube")
    assert s.blocked_by() == blocked


def test_start_replay_is_refused_like_start():
    s = RewindScheduler(max_rewinds=0)
    with pytest.raises(StateError, match=re.escape("RewindScheduler used before reset(instruction)")):
        RewindScheduler().start_replay()
    s.reset("lift the cube")
    with pytest.raises(StateError, match=re.escape("cannot start a rewind now: max_rewinds")):
        s.start_replay()
    assert s.rewinds == 0


@given(st.integers(0, 4), st.lists(st.booleans(), max_size=12))
def test_start_replay_equals_a_rewind_of_no_queries(cooldown, events):
    replay, zero = RewindScheduler(cooldown=cooldown), RewindScheduler(cooldown=cooldown)
    for s in (replay, zero):
        s.reset("task")
    for anomaly in events:
        if anomaly and replay.can_start():
            replay.start_replay()
            zero.start(0)
        else:
            replay.advance()
            zero.advance()
        assert replay.state_dict() == zero.state_dict()


@given(st.lists(st.tuples(*[st.floats(-1, 1)] * 7), max_size=30))
def test_reverse_motion_with_reversed_gripper_is_its_own_inverse(actions):
    """Reversing the reversed motion gives the recorded motion back, exactly."""
    assert reverse_motion(reverse_motion(actions, gripper="reverse"), gripper="reverse") == tuple(actions)


@pytest.mark.parametrize("gripper", ["hold", "reverse", "open"])
def test_reverse_replay_recovers_with_reverse_motion(gripper):
    replay = ReverseReplay(horizon=3, gripper=gripper)
    recorded = [act(0.1), act(0.2), act(0.3, g=1.0)]
    replay.record(recorded)
    assert replay.recovery_actions() == reverse_motion(recorded, gripper=gripper)
    assert reverse_motion([], gripper=gripper) == ()
    assert (GRIPPER_INDEX, GRIPPER_OPEN) == (6, -1.0)
