"""The gripper openings the ``empty_grasp`` detector separates: open, closed on air, around each object.

For each task, the scripted expert runs one episode from a fixed initial state without rendering,
and the finger distance (``Observation.gripper_opening``, metres) is read after every step: the
opening at the reset, the smallest opening while the expert holds the object (its width), and
then, from the same initial state, the opening after the gripper closes for 20 steps in the air.
docs/detectors.md (``EmptyGrasp``) quotes it::

    MUJOCO_GL=egl python benchmarks/gripper_widths.py --tasks libero_object
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument(
        "--tasks", default="libero_object", help="a suite (all its tasks) or task names, comma separated"
    )
    p.add_argument("--init-state", type=int, default=0)
    args = p.parse_args(argv)

    from spr_reference.eval.suites import expand_tasks
    from spr_reference.expert.scripted import ScriptedExpert
    from spr_reference.loop.runner import run_episode
    from spr_reference.sim import EnvConfig, make_env

    try:
        tasks = expand_tasks(args.tasks)
    except (KeyError, ValueError) as err:
        print(f"gripper_widths: {err}", file=sys.stderr)
        return 2
    close = np.array([0.0, 0, 0, 0, 0, 0, 1.0])
    print("task success open held closed-on-air (metres)")
    for task in tasks:
        env = make_env(task, EnvConfig(image_size=64))
        widths: list[float] = []
        grasped: list[float] = []

        def read(env, observation, action, widths=widths, grasped=grasped):
            widths.append(observation.gripper_opening)
            if action is not None and action[-1] > 0:
                grasped.append(observation.gripper_opening)

        result = run_episode(env, ScriptedExpert(env), init_state=args.init_state, render=False, hooks=[read])
        held = float(np.median(grasped[len(grasped) // 2 :])) if grasped else float("nan")
        observation = env.reset(args.init_state, render=False)
        for _ in range(20):
            observation = env.step(close, render=False)
        print(
            f"{task} {result.success} {widths[0]:.4f} {held:.4f} {observation.gripper_opening:.4f}",
            flush=True,
        )
        env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
