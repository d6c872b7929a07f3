"""How close the ``+home`` rewind's pose controller brings an offset arm to its start pose.

For each task, offset norm and seed: the arm starts with ``robot-init``'s joint offset, then
the controller (:func:`spr_reference.expert.home.home_actions`) runs chunks of 8 steps; printed are
the start's distance (cm) and turn (degrees) from :attr:`SimEnv.home_pose` and both after 3 and 6
chunks (one and two rewinds of the default 3 queries).

    MUJOCO_GL=egl python benchmarks/home_rewind.py --tasks lift,libero_object/1 --norms 0.1,0.2 --seeds 4
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial.transform import Rotation

from spr_reference.conditions.perturbations import PerturbationSet, RobotInitJoints
from spr_reference.expert.home import home_actions
from spr_reference.sim.env import EnvConfig, SimEnv, make_env


def _off(env: SimEnv, pos: np.ndarray) -> tuple[float, float]:
    home_pos, home_rot = env.home_pose
    turn = Rotation.from_matrix(env.grip_rotation @ home_rot.T).magnitude()
    return float(np.linalg.norm(pos - home_pos) * 100), float(np.degrees(turn))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="lift,libero_object/1")
    parser.add_argument("--norms", default="0.1,0.2", help="robot-init offset norms (radians)")
    parser.add_argument("--seeds", type=int, default=4)
    args = parser.parse_args()
    print("| task | offset (rad) | seed | start: cm / deg | after 3 chunks | after 6 chunks |")
    print("|---|---:|---:|---|---|---|")
    for task in args.tasks.split(","):
        env = make_env(task, EnvConfig(image_size=64))
        try:
            for norm in (float(n) for n in args.norms.split(",")):
                for seed in range(args.seeds):
                    env.set_perturbations(PerturbationSet(seed=seed, items=(RobotInitJoints(norm=norm),)))
                    obs = env.reset(0, render=False)
                    cells = [_off(env, obs.eef_pos)]
                    for chunk in range(6):
                        for action in home_actions(obs.eef_pos, obs.eef_quat, env.home_pose, 8):
                            obs = env.step(action, render=False)
                        if chunk in (2, 5):
                            cells.append(_off(env, obs.eef_pos))
                    text = " | ".join(f"{cm:.2f} / {deg:.2f}" for cm, deg in cells)
                    print(f"| {task} | {norm:g} | {seed} | {text} |", flush=True)
        finally:
            env.close()


if __name__ == "__main__":
    main()
