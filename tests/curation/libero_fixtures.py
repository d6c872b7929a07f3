"""Public-format datasets made by the harness (sim): LIBERO's release, its no-noops regeneration and
LeRobot v2.1/v3.0 conversions of that, from a few short scripted-expert demos of one LIBERO task.

- :class:`LiberoRecorder` records a demo the way LIBERO's ``scripts/create_dataset.py`` does: it
  steps, then records the observation (so ``obs[k]`` follows ``actions[k]`` while ``states[k]``
  precedes it), skips the first 5 steps, and keeps the raw (upside-down) renders;
- :func:`regenerate_no_noops` replays such a demo as OpenVLA's ``regenerate_libero_dataset.py``
  does: reset to ``states[0]``, 10 settling steps, then every action that is not a no-op, with
  the observation recorded *before* it, at 256 px; a replay that does not succeed is dropped.

Every 10th frame also gets a gripper mask (MuJoCo segmentation, raw orientation) and the
harness's own grip pixel, kept in ``LiberoDemo.extras`` (test data, not written to the files).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .dataset_writers import (
    LiberoDemo,
    write_lerobot_v21,
    write_lerobot_v30,
    write_libero_hdf5,
    write_nonoops_hdf5,
)
from .synthetic_sources import lerobot_episode

TASK = "libero_spatial/0"
CAP_INDEX = 5  # create_dataset.py:123: "cap_index = 5", the first steps are not recorded
MASK_EVERY = 10


def gripper_mask(env: Any, size: int) -> NDArray[np.bool_]:
    """Pixels of the gripper's geoms in the raw (upside-down) agentview render."""
    seg = env.sim.render(camera_name="agentview", width=size, height=size, segmentation=True)
    model = env.sim.model
    ids = [i for i in range(model.ngeom) if (model.geom_id2name(i) or "").startswith("gripper0_")]
    return np.asarray((seg[..., 0] == 5) & np.isin(seg[..., 1], ids))  # 5: mjOBJ_GEOM


class _Frames:
    """The per-step observation record both writers share."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.rows: dict[str, list[Any]] = {}
        self.extras: dict[str, dict[int, Any]] = {"masks": {}, "grip_pixels": {}}

    def add(self, env: Any, obs: Any) -> None:
        from robosuite.utils.transform_utils import quat2axisangle

        k = len(self.rows.get("ee_pos", []))
        values = {
            "agentview": env.render(size=self.size)[::-1, ::-1],  # raw render: upside down
            "eye_in_hand": env.render("robot0_eye_in_hand", size=self.size)[::-1, ::-1],
            "ee_pos": np.asarray(obs.eef_pos, dtype=np.float64),
            "ee_ori": np.asarray(quat2axisangle(np.asarray(obs.eef_quat)), dtype=np.float64),
            "gripper_states": np.asarray(obs.gripper_qpos, dtype=np.float64),
            "joint_states": np.asarray(obs.joint_pos, dtype=np.float64),
            "robot_states": np.concatenate([obs.gripper_qpos, obs.eef_pos, obs.eef_quat]),
        }
        for key, value in values.items():
            self.rows.setdefault(key, []).append(np.ascontiguousarray(value))
        if k % MASK_EVERY == 0:
            self.extras["masks"][k] = gripper_mask(env, self.size)
            point = env.camera_model().project(obs.eef_pos, self.size, self.size)
            self.extras["grip_pixels"][k] = (point.col, point.row)

    def demo(
        self, actions: list[Any], states: list[Any], robot_states: list[Any] | None = None
    ) -> LiberoDemo:
        rows = {k: np.stack(v) for k, v in self.rows.items()}
        return LiberoDemo(
            actions=np.stack(actions).astype(np.float64),
            states=np.stack(states),
            robot_states=np.stack(robot_states) if robot_states is not None else rows["robot_states"],
            agentview=rows["agentview"],
            eye_in_hand=rows["eye_in_hand"],
            ee_pos=rows["ee_pos"],
            ee_ori=rows["ee_ori"],
            gripper_states=rows["gripper_states"],
            joint_states=rows["joint_states"],
            extras=self.extras,
        )


class LiberoRecorder:
    """A runner hook recording as ``create_dataset.py`` does (see the module docstring)."""

    def __init__(self, size: int = 128) -> None:
        self.size = size
        self.frames = _Frames(size)
        self.actions: list[NDArray[np.float64]] = []
        self.states: list[NDArray[np.float64]] = []
        self._step = 0
        self._before: NDArray[np.float64] | None = None

    def __call__(self, env: Any, obs: Any, action: NDArray[np.float64] | None) -> None:
        if action is not None:
            if self._step >= CAP_INDEX:
                self.states.append(self._before)  # the state before this action
                self.actions.append(np.asarray(action, dtype=np.float64))
                self.frames.add(env, obs)  # the observation after it
            self._step += 1
        self._before = env.get_state()

    def demo(self, env: Any) -> LiberoDemo:
        out = self.frames.demo(self.actions, self.states)
        out.model_file = env.sim.model.get_xml()
        return out


def record_libero_demo(
    env: Any, init_state: int, *, max_steps: int | None = None, faults: tuple = ()
) -> LiberoDemo:
    """One scripted-expert demo recorded as LIBERO's release stores it."""
    from spr_reference.expert import ScriptedExpert
    from spr_reference.expert.scripted import ExpertConfig
    from spr_reference.loop import run_episode

    recorder = LiberoRecorder()
    expert = ScriptedExpert(env, ExpertConfig(chunk_size=1))
    run_episode(
        env, expert, init_state=init_state, render=False, hooks=[recorder], max_steps=max_steps, faults=faults
    )
    return recorder.demo(env)


def is_noop(action: NDArray[np.float64], prev: NDArray[np.float64] | None, threshold: float = 1e-4) -> bool:
    """regenerate_libero_dataset.py:46-68."""
    if prev is None:
        return bool(np.linalg.norm(action[:-1]) < threshold)
    return bool(np.linalg.norm(action[:-1]) < threshold and action[-1] == prev[-1])


def regenerate_no_noops(env: Any, raw: LiberoDemo, size: int = 256) -> LiberoDemo | None:
    """regenerate_libero_dataset.py:114-199 with the harness as the environment."""
    obs = env.reset(raw.states[0], render=False)  # set_init_state, then 10 dummy steps (settle)
    frames = _Frames(size)
    states: list[Any] = []
    actions: list[Any] = []
    robot_states: list[Any] = []
    for action in raw.actions:
        if is_noop(action, actions[-1] if actions else None):
            continue
        if not states:
            states.append(raw.states[0])
            robot_states.append(raw.robot_states[0])
        else:
            states.append(env.get_state())
            robot_states.append(np.concatenate([obs.gripper_qpos, obs.eef_pos, obs.eef_quat]))
        actions.append(action)
        frames.add(env, obs)  # before the action
        obs = env.step(action)
    if not env.check_success():
        return None
    return frames.demo(actions, states, robot_states)


def make_datasets(root: Path) -> dict[str, Any]:
    """The four datasets under ``root`` and the demos they hold (with their test extras)."""
    from spr_reference.conditions.faults import DropObject, Trigger
    from spr_reference.sim import make_env
    from spr_reference.sim.env import EnvConfig
    from spr_reference.sim.tasks import get_task

    spec = get_task(TASK)
    assert spec.bddl_file is not None
    name = Path(spec.bddl_file).stem
    env = make_env(TASK, EnvConfig(image_size=128))
    try:
        raw = [
            record_libero_demo(env, 1, max_steps=25),  # cut short: no grasp, its replay fails
            record_libero_demo(
                env, 0, faults=(DropObject(trigger=Trigger(on="grasped", delay=3), duration=15),)
            ),
        ]
        regenerated = {i: regenerate_no_noops(env, demo) for i, demo in enumerate(raw)}
    finally:
        env.close()
    kept = {i: d for i, d in regenerated.items() if d is not None}
    libero = root / "libero_spatial" / f"{name}_demo.hdf5"
    libero.parent.mkdir(parents=True)
    bddl_content = Path(spec.bddl_file).read_text()
    write_libero_hdf5(
        libero,
        raw,
        instruction=spec.instruction,
        bddl_file_name=spec.bddl_file,
        bddl_content=bddl_content,
        problem_name="libero_tabletop_manipulation",
    )
    nonoops = root / "libero_spatial_no_noops" / f"{name}_demo.hdf5"
    nonoops.parent.mkdir(parents=True)
    write_nonoops_hdf5(nonoops, kept)
    episodes = [lerobot_episode(d, spec.instruction) for d in kept.values()]  # openpi's conversion
    write_lerobot_v21(root / "lerobot_v21", episodes)
    write_lerobot_v30(root / "lerobot_v30", episodes)
    return {
        "libero": libero,
        "no-noops": nonoops,
        "lerobot_v21": root / "lerobot_v21",
        "lerobot_v30": root / "lerobot_v30",
        "raw": raw,
        "kept": kept,
        "instruction": spec.instruction,
    }
