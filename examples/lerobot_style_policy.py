"""The monitor around a LeRobot-style policy, without lerobot installed.

``FakeLeRobotPolicy`` has what a LeRobot policy has: ``select_action(batch)``,
``predict_action_chunk(batch)`` returning ``(batch, steps, dim)``, ``reset()``, ``config.n_action_steps``
and the task in ``batch["task"]``. Being a progress-aware VLA it also keeps its last answer text in
``last_answer``. Midway the robot gets stuck: the planned trajectory freezes, the monitor's
stagnation detector fires, the queued actions are flushed and the task becomes
``return to initial position`` for three queries.

Run it:  python examples/lerobot_style_policy.py
"""

from __future__ import annotations

from typing import Any

from progress_monitor import MonitoredLeRobotPolicy, Plan, Point, QueryInfo, format_plan

TASK = "open the top drawer"


class FakeConfig:
    n_action_steps = 4  # LeRobot executes this many actions of each 8-step chunk


class FakeLeRobotPolicy:
    def __init__(self) -> None:
        self.config = FakeConfig()
        self.calls = 0
        self.last_answer: str | None = None

    def reset(self) -> None:
        self.calls = 0

    def predict_action_chunk(self, batch: dict[str, Any]) -> list[list[list[float]]]:
        self.calls += 1
        task = batch["task"][0]
        stuck = task == TASK and 6 <= self.calls <= 14  # the gripper is caught on the handle
        x = 120 if stuck else 100 + 3 * self.calls
        plan = Plan(count=1, trajectory=(Point(x, 80), Point(150, 60)))
        self.last_answer = format_plan(plan)
        return [[[0.01 * self.calls, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]] * 8]

    def select_action(self, batch: dict[str, Any]) -> list[list[float]]:
        raise NotImplementedError("the wrapper keeps its own queue and never calls this")


def report(info: QueryInfo) -> None:
    """Called after every model query (the dropped ones too), as in every adapter."""
    decision = info.decision
    where = f"episode {info.episode_id} query {info.query:2d} (env step {info.env_step:2d})"
    if decision.anomaly is not None:
        print(f"{where}: {decision.anomaly.detector} fired: {decision.anomaly.reason}")
        print(f"{where}: queue flushed; next task: {decision.instruction!r}")
    if decision.rewind_ended:
        print(f"{where}: rewind over, the task is {decision.instruction!r} again")


def main() -> None:
    policy = MonitoredLeRobotPolicy(FakeLeRobotPolicy(), on_query=report)
    policy.reset()
    for _ in range(80):
        action = policy.select_action({"task": [TASK], "observation.state": None})
        _ = action  # a (batch, dim) action: send it to the robot here
    print(
        f"{policy.queries} model queries; n_action_steps = {policy.n_action_steps} (from the policy config)"
    )


if __name__ == "__main__":
    main()
