"""The whole See-Plan-Rewind loop in simulation, before any model is trained.

The scripted expert writes the answer a perfect SPR model would give (as text), the runner parses
it and feeds it to the progress monitor, and the monitor's instruction goes back to the expert.
A fault drops the cube during transport: the remaining-subtask count rises, the monitor rewinds
("return to initial position" for 3 queries), and the expert resumes and finishes the task.

Run: ``PYTHONPATH=src python examples/closed_loop_sim.py``
"""

from __future__ import annotations

import sys

from progress_monitor import ProgressMonitor
from spr_reference.conditions import DropObject, Trigger
from spr_reference.expert import ExpertConfig, ScriptedExpert
from spr_reference.loop import run_episode
from spr_reference.sim import make_env


def main() -> int:
    with make_env("stack") as env:
        expert = ScriptedExpert(env, ExpertConfig(chunk_size=8, answer_format="text"))
        result = run_episode(
            env,
            expert,
            ProgressMonitor(),
            init_state=0,
            render=False,
            max_steps=400,
            faults=[DropObject(trigger=Trigger(on="lifted"), duration=15)],
        )
    for q in result.queries:
        count = q.plan.count if q.plan is not None else None
        sys.stdout.write(f"step {q.step:3d}  count {count}  {q.instruction}\n")
    sys.stdout.write(
        f"success={result.success} steps={result.steps} rewinds={result.rewinds} faults={result.faults}\n"
    )
    return 0 if result.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
