"""Failure modes from the simulator: the tracker's bookkeeping, the classification, a real episode."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from spr_reference.eval.failure_modes import FAILURE_MODES, LIFT_M, GraspTrace, GraspTracker, failure_mode


@dataclass
class _FakeEnv:
    """Plays back (held, height) per step for one object ``obj``; the reset height is ``z0``."""

    steps: list[tuple[bool, float]]
    z0: float = 0.8
    at: int = -1

    @property
    def goals(self) -> tuple[SimpleNamespace, ...]:
        return (SimpleNamespace(obj="obj"),)

    def is_grasping(self, name: str) -> bool:
        assert name == "obj"
        return self.steps[self.at][0]

    def object_pose(self, name: str) -> SimpleNamespace:
        z = self.z0 if self.at < 0 else self.steps[self.at][1]
        return SimpleNamespace(pos=np.array([0.0, 0.0, z]))


def _play(env: _FakeEnv, tracker: GraspTracker) -> GraspTrace:
    env.at = -1
    tracker(env, None, None)
    for at in range(len(env.steps)):
        env.at = at
        tracker(env, None, np.zeros(7))
    return tracker.trace()


@pytest.mark.parametrize(
    ("steps", "success", "mode"),
    [
        ([(False, 0.8)] * 5, False, "never grasped"),
        ([(False, 0.8), (True, 0.8), (True, 0.8 + LIFT_M / 2)], False, "grasped, not lifted"),
        ([(True, 0.8), (True, 0.9), (False, 0.8)], False, "lifted, then lost"),
        ([(True, 0.8), (True, 0.9), (True, 0.9)], False, "held to the end"),
        ([(True, 0.9), (False, 0.85)], True, "success"),
        ([(False, 0.8)], True, "success"),  # the task's check decides, whatever the fingers did
    ],
)
def test_failure_modes_table(steps: list[tuple[bool, float]], success: bool, mode: str) -> None:
    assert failure_mode(_play(_FakeEnv(steps), GraspTracker()), success=success) == mode


def test_the_trace_counts_steps_from_one_and_a_reset_starts_afresh() -> None:
    tracker = GraspTracker()
    trace = _play(_FakeEnv([(False, 0.8), (True, 0.81), (True, 0.95), (False, 0.85)]), tracker)
    assert trace == GraspTrace("obj", 2, 2, pytest.approx(0.15), False)
    assert trace.to_dict() == {"obj": "obj", "first_grasp": 2, "grasp_steps": 2, "max_lift": 0.15,
                               "held_at_end": False}  # fmt: skip
    again = _play(_FakeEnv([(False, 0.8)] * 3), tracker)
    assert again == GraspTrace("obj", None, 0, 0.0, False)


def test_a_task_without_a_goal_object_is_never_grasped() -> None:
    env = SimpleNamespace(goals=())
    tracker = GraspTracker()
    tracker(env, None, None)
    tracker(env, None, np.zeros(7))
    assert tracker.trace() == GraspTrace(None, None, 0, 0.0, False)


@given(st.lists(st.tuples(st.booleans(), st.floats(0.0, 2.0)), max_size=30), st.booleans())
def test_every_episode_has_one_mode_and_success_only_when_it_succeeded(
    steps: list[tuple[bool, float]], success: bool
) -> None:
    trace = _play(_FakeEnv(steps), GraspTracker())
    mode = failure_mode(trace, success=success)
    assert mode in FAILURE_MODES and (mode == "success") == success
    assert trace.grasp_steps == sum(held for held, _ in steps)
    assert (trace.first_grasp is None) == (trace.grasp_steps == 0)
    assert trace.max_lift >= 0.0


@pytest.mark.sim
def test_an_evaluated_lift_episode_records_the_grasp_and_its_mode(tmp_path: Path) -> None:
    from spr_reference.eval import EvalConfig, plan_jobs, run_job

    config = EvalConfig(tasks=["lift"], suites=["nominal"], policies=["expert+no-monitor"], episodes=1,
                        out=tmp_path, max_steps=200, image_size=64, backend="serial",
                        progress=False)  # fmt: skip
    (job,) = plan_jobs(config)
    heights: list[float] = []

    def read_height(env: Any, observation: Any, action: Any) -> None:
        heights.append(float(env.object_pose("cube").pos[2]))

    record = run_job(job, hooks=[read_height])
    assert record["status"] == "ok", record.get("error")
    assert record["success"] and record["failure_mode"] == "success"
    assert len(heights) == record["steps"] + 1  # after the reset and after every step
    assert max(heights) - heights[0] == pytest.approx(record["grasp"]["max_lift"], abs=1e-3)
    assert run_job(job)["steps"] == record["steps"]  # a reading hook leaves the episode as it was
    grasp = record["grasp"]
    assert grasp["obj"] and grasp["first_grasp"] is not None and grasp["first_grasp"] <= record["steps"]
    assert grasp["max_lift"] > LIFT_M and grasp["held_at_end"]
