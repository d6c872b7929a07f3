"""The monitor beside a gymnasium environment: its decision arrives in ``info``.

``ReachEnv`` is a tiny 1-D "robot" that must push a block to x = 1 and come back (two subtasks).
At step 7 the block slips back to the start. The fake policy plans from what it sees and writes
SPR answers; the wrapper observes each answer (``{"action": ..., "answer": ...}``) and reports the
monitor's decision in ``info["progress_monitor"]``: the instruction for the next query, whether to
drop queued actions, and the full decision event.

Needs gymnasium:  pip install -e ".[gym]"  (from a progress-monitor clone)
Run it:  python examples/gym_wrapper.py
"""

from __future__ import annotations

import sys
from typing import Any

try:
    import gymnasium
    from gymnasium import spaces
except ImportError:
    sys.exit('this example needs gymnasium: pip install -e ".[gym]" (from a progress-monitor clone)')

from progress_monitor import Plan, Point, format_plan
from progress_monitor.adapters import ProgressMonitorWrapper

TASK = "push the block to the line, then come back"


class ReachEnv(gymnasium.Env[Any, Any]):
    observation_space = spaces.Box(0.0, 1.0, shape=(2,))
    action_space = spaces.Box(-0.2, 0.2, shape=(1,))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.hand, self.block, self.t = 0.0, 0.1, 0
        return (self.hand, self.block), {"instruction": TASK}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self.t += 1
        self.hand = min(1.0, max(0.0, self.hand + float(action[0])))
        if self.hand >= self.block - 0.05 and self.block < 1.0:
            self.block = min(1.0, self.hand + 0.05)
        if self.t == 7:
            self.block = 0.1  # the block slips back
        done = self.block >= 1.0 and self.hand <= 0.05
        return (self.hand, self.block), float(done), done, self.t >= 60, {}


def policy(obs: tuple[float, float], instruction: str) -> tuple[list[float], str]:
    """A fake VLA: one action and its SPR answer, planned from the observation."""
    hand, block = obs
    if instruction == "return to initial position":
        target, count = 0.0, 2
    elif block < 1.0:
        target, count = 1.0, 2
    else:
        target, count = 0.0, 1
    plan = Plan(count=count, trajectory=(Point(round(255 * hand), 128), Point(round(255 * target), 128)))
    return [max(-0.2, min(0.2, target - hand))], format_plan(plan)


def main() -> None:
    env = ProgressMonitorWrapper(ReachEnv())
    obs, info = env.reset(seed=0)
    for t in range(60):
        report = info["progress_monitor"]
        action, answer = policy(obs, report["instruction"])
        obs, reward, terminated, truncated, info = env.step({"action": action, "answer": answer})
        new = info["progress_monitor"]
        anomaly = new["decision"]["anomaly"]
        if anomaly is not None:
            print(f"step {t:2d}: {anomaly['detector']} fired: {anomaly['reason']}")
        if new["drop_queued_actions"]:
            print(f"step {t:2d}: instruction is now {new['instruction']!r} (queued actions dropped)")
        if terminated or truncated:
            print(f"step {t:2d}: episode over, reward {reward}")
            break


if __name__ == "__main__":
    main()
