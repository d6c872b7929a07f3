"""The monitor inside a generic policy loop, with a toy policy that writes SPR answers as text.

The toy task has two subtasks (pick the bowl, place it on the plate), 8 queries of progress each.
At query 11 the bowl slips out during transport: the policy's plan goes back to two remaining
subtasks, and the monitor sees the count regress. Later the arm is blocked for a while and the policy
keeps planning the same trajectory: the monitor sees the plan stagnate. Each time it rewinds ("return
to initial position" for 3 queries), and the episode still finishes.

Run it:  python examples/monitor_loop.py
"""

from __future__ import annotations

from progress_monitor import (
    REWIND_INSTRUCTION,
    MonitorConfig,
    Plan,
    Point,
    ProgressMonitor,
    Subtask,
    format_plan,
)

TASK = "pick up the black bowl and place it on the plate"
START = Point(128, 40)
PICK = Subtask("pick up the black bowl", Point(82, 146))
PLACE = Subtask("place it on the plate", Point(178, 89))
QUERIES_PER_SUBTASK = 8


def lerp(a: Point, b: Point, t: float) -> Point:
    return Point(round(a.x + (b.x - a.x) * t), round(a.y + (b.y - a.y) * t))


class ToyPolicy:
    """A stand-in for a VLA model: from the instruction and its (hidden) progress, an SPR answer."""

    def __init__(self) -> None:
        self.progress = 0  # queries of useful work done; 16 = task complete

    @property
    def done(self) -> bool:
        return self.progress >= 2 * QUERIES_PER_SUBTASK

    def gripper(self) -> Point:
        if self.progress < QUERIES_PER_SUBTASK:
            return lerp(START, PICK.point, self.progress / QUERIES_PER_SUBTASK)
        return lerp(PICK.point, PLACE.point, self.progress / QUERIES_PER_SUBTASK - 1)

    def __call__(self, instruction: str, query: int) -> str:
        if instruction == REWIND_INSTRUCTION:
            self.progress = 0  # back at the start, the bowl where it fell
            return format_plan(Plan(count=2, subtasks=(PICK, PLACE), trajectory=(START,)))
        if query == 11:
            self.progress = 3  # the bowl slipped out of the gripper
        blocked = 24 <= query < 36
        if not blocked:
            self.progress += 1
        remaining = (PICK, PLACE) if self.progress < QUERIES_PER_SUBTASK else (PLACE,)
        here, goal = self.gripper(), remaining[0].point
        trajectory = tuple(lerp(here, goal, k / 4) for k in range(5))
        return format_plan(Plan(count=len(remaining), subtasks=remaining, trajectory=trajectory))


def main() -> None:
    policy = ToyPolicy()
    monitor = ProgressMonitor(MonitorConfig.preset("paper"))
    monitor.reset(TASK)
    instruction = TASK
    for query in range(80):
        answer = policy(instruction, query)
        decision = monitor.step(answer)
        if decision.anomaly is not None:
            print(f"query {query:2d}: {decision.anomaly.detector} fired: {decision.anomaly.reason}")
        if decision.rewind_started:
            print(f"query {query:2d}: rewind starts (drop queued actions: {decision.drop_queued_actions})")
        if decision.rewind_ended:
            print(f"query {query:2d}: rewind over, back to {decision.instruction!r}")
        instruction = decision.instruction
        if policy.done:
            break
    rewinds = sum(e["rewind_started"] for e in monitor.events)
    outcome = "complete" if policy.done else "not complete"
    print(f"task {outcome} after {len(monitor.events)} queries, {rewinds} rewinds")


if __name__ == "__main__":
    main()
