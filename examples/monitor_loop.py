"""The monitor inside a generic policy loop, with a toy policy that writes SPR answers.

The toy policy works through two subtasks. At query 6 the object "drops": the policy's plan goes
back to two remaining subtasks (count regression). Later the arm gets stuck and the policy keeps
planning the same trajectory (stagnation). The monitor catches both and rewinds.

Run it:  python examples/monitor_loop.py
"""

from __future__ import annotations

from progress_monitor import Plan, Point, ProgressMonitor, Subtask, format_plan

TASK = "pick up the black bowl and place it on the plate"
PICK = Subtask("pick up the black bowl", Point(82, 146))
PLACE = Subtask("place it on the plate", Point(178, 89))


class ToyPolicy:
    """A stand-in for a VLA model: given the instruction, it writes an SPR answer as text."""

    def __init__(self) -> None:
        self.progress = 0  # queries of useful work done
        self.gripper = Point(128, 40)

    def __call__(self, instruction: str, query: int) -> str:
        if instruction == "return to initial position":
            self.gripper = Point(128, 40)
            plan = Plan(count=2, subtasks=(PICK, PLACE), trajectory=(self.gripper,))
            return format_plan(plan)
        if query == 6:
            self.progress = 1  # the bowl slipped out of the gripper: back to the first subtask
        stuck = 18 <= query < 30
        if not stuck:
            self.progress += 1
        remaining = (PICK, PLACE) if self.progress < 4 else (PLACE,)
        target = remaining[0].point
        step = min(self.progress % 4 + 1, 4)
        self.gripper = Point(
            self.gripper.x + (target.x - self.gripper.x) * step // 4,
            self.gripper.y + (target.y - self.gripper.y) * step // 4,
        )
        trajectory = (self.gripper, target)
        plan = Plan(count=len(remaining), subtasks=remaining, trajectory=trajectory)
        return format_plan(plan)


def main() -> None:
    policy = ToyPolicy()
    monitor = ProgressMonitor.from_preset("paper")
    monitor.reset(TASK)
    instruction = TASK
    for query in range(40):
        answer = policy(instruction, query)
        decision = monitor.step(answer)
        if decision.anomaly is not None:
            print(f"query {query:2d}: {decision.anomaly.detector} fired: {decision.anomaly.reason}")
        if decision.rewind_started:
            print(f"query {query:2d}: rewind starts; drop queued actions = {decision.drop_queued_actions}")
        if decision.rewind_ended:
            print(f"query {query:2d}: rewind over, back to {decision.instruction!r}")
        instruction = decision.instruction
    starts = sum(e["rewind_started"] for e in monitor.events)
    print(f"{len(monitor.events)} queries, {starts} rewinds")


if __name__ == "__main__":
    main()
