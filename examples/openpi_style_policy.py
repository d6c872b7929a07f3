"""The monitor around an openpi-style policy (``infer(obs) -> dict``, ``reset()``).

A fake SPR model answers in text. At query 5 the "object slips": the model plans two remaining
subtasks again. ``MonitoredPolicy`` (as the action-chunk broker, 4 actions per chunk) catches the
regression, drops the chunk the lost policy just planned, queries again at once under
``return to initial position`` for 3 queries, then gives the task back. Every query is logged with
``RolloutLogWriter.log_query`` (the adapters' ``on_query`` callback) so the run can be replayed
offline.

Run it:  python examples/openpi_style_policy.py
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from progress_monitor import (
    MonitoredPolicy,
    Plan,
    Point,
    QueryInfo,
    RolloutLogWriter,
    Subtask,
    format_plan,
    iter_episodes,
)

TASK = "pick up the black bowl and place it on the plate"
PICK = Subtask("pick up the black bowl", Point(82, 146))
PLACE = Subtask("place it on the plate", Point(178, 89))


class FakeSprPolicy:
    """Stands in for an openpi policy server: obs in, {"text", "actions"} out."""

    def __init__(self) -> None:
        self.queries = 0

    def reset(self) -> None:
        self.queries = 0

    def infer(self, obs: dict) -> dict:
        self.queries += 1
        if obs["prompt"] == "return to initial position":
            plan = Plan(count=2, subtasks=(PICK, PLACE), trajectory=(Point(128, 40),))
        else:
            done = self.queries >= 3 and not 5 <= self.queries <= 6  # the bowl slips at queries 5-6
            remaining = (PLACE,) if done else (PICK, PLACE)
            plan = Plan(count=len(remaining), subtasks=remaining, trajectory=(Point(100 + self.queries, 60),))
        chunk = [[0.01 * self.queries, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]] * 8
        return {"text": format_plan(plan), "actions": chunk}


def main() -> None:
    log_path = Path(tempfile.mkdtemp()) / "openpi_rollouts.jsonl"
    with RolloutLogWriter(log_path, meta={"example": "openpi"}) as log:

        def record(info: QueryInfo) -> None:  # called for every model query, dropped chunks included
            log.log_query(info)  # episode id, query index, env step, the text and the monitor's plan
            decision, step = info.decision, info.env_step
            if decision.anomaly is not None:
                print(f"env step {step:2d}: {decision.anomaly.detector} fired: {decision.anomaly.reason}")
                print(f"env step {step:2d}: chunk dropped, querying again with {decision.instruction!r}")
            if decision.rewind_ended:
                print(f"env step {step:2d}: rewind over, back to {decision.instruction!r}")

        policy = MonitoredPolicy(FakeSprPolicy(), action_horizon=4, on_query=record)
        policy.reset(TASK, episode_id="ep0")
        for _ in range(48):
            action = policy.infer({"prompt": TASK, "observation/image": None})["actions"]
            _ = action  # one 7-DoF action per call: step your environment with it here
        log.end_episode("ep0", success=True, length=48)
    (episode,) = iter_episodes([log_path])
    rewinding = sum(q.rewinding for q in episode.queries)
    print(f"{policy.queries} model queries logged to {log_path} ({rewinding} under the rewind instruction)")


if __name__ == "__main__":
    main()
