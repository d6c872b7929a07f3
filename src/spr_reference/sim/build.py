"""Building the simulators underneath :class:`~spr_reference.sim.env.SimEnv`.

robosuite 1.4 ``Lift``/``Stack`` with the ``OSC_POSE`` controller, or a LIBERO ``ControlEnv`` from
the task's BDDL file, both with an offscreen renderer, no camera observations and soft resets.
Model construction draws from numpy's global RNG (robosuite samples its cube sizes there), so it
runs under a fixed seed and gives the caller's global RNG state back untouched.

Example:
    >>> raw = build_raw_env(get_task("lift"), EnvConfig())  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from spr_reference.sim._backend import libero_modules, robosuite
from spr_reference.sim.observation import EnvConfig
from spr_reference.sim.tasks import TaskSpec

__all__ = [
    "MODEL_SEED",
    "build_raw_env",
    "global_rng_seeded",
    "robosuite_init_states",
    "robosuite_sample_state",
]

MODEL_SEED: Final = 0
_ROBOSUITE_INIT_SEED: Final = 20240607
_N_ROBOSUITE_INIT_STATES: Final = 50


@contextmanager
def global_rng_seeded(seed: int) -> Iterator[None]:
    """Run robosuite/LIBERO code that draws from numpy's global RNG under a fixed seed, then
    give the caller's global RNG state back untouched."""
    saved = np.random.get_state()
    try:
        np.random.seed(seed)
        yield
    finally:
        np.random.set_state(saved)


def _robosuite_env(task: TaskSpec, config: EnvConfig) -> Any:
    suite = robosuite()
    controller = suite.load_controller_config(default_controller="OSC_POSE")
    return suite.make(
        task.env_class,
        robots="Panda",
        controller_configs=controller,
        has_renderer=False,
        has_offscreen_renderer=True,
        use_camera_obs=False,
        use_object_obs=True,
        camera_names=config.camera,
        control_freq=config.control_freq,
        horizon=10_000,
        ignore_done=True,
        hard_reset=False,
        initialization_noise=None,
        reward_shaping=False,
    )


def _libero_env(task: TaskSpec, config: EnvConfig) -> Any:
    envs = libero_modules()["envs"]
    return envs.env_wrapper.ControlEnv(
        bddl_file_name=task.bddl_file,
        use_camera_obs=False,
        has_offscreen_renderer=True,
        camera_names=[config.camera, "robot0_eye_in_hand"],
        camera_heights=config.image_size,
        camera_widths=config.image_size,
        control_freq=config.control_freq,
        horizon=10_000,
        ignore_done=True,
        hard_reset=False,
    )


def build_raw_env(task: TaskSpec, config: EnvConfig) -> Any:
    """The robosuite env (``lift``/``stack``) or LIBERO ``ControlEnv`` of ``task``, built under
    :data:`MODEL_SEED` so every process builds the same world."""
    with global_rng_seeded(MODEL_SEED):
        return _libero_env(task, config) if task.family == "libero" else _robosuite_env(task, config)


def robosuite_init_states(rs_env: Any, env_class: str) -> NDArray[np.float64]:
    """The 50 fixed initial states of a robosuite ``Lift``/``Stack`` env, ``(50, state_dim)``.

    Cube poses are drawn from ``numpy.random.default_rng([20240607, i])`` (lift: within 3 cm of
    the table centre; stack: two cubes within 8 cm, at least 7 cm apart), yaw uniform.
    """
    with global_rng_seeded(_ROBOSUITE_INIT_SEED):  # its placement sampler draws; the cubes are re-placed
        rs_env.reset()
    base = rs_env.sim.get_state().flatten()
    return np.stack(
        [
            robosuite_sample_state(rs_env, env_class, base, np.random.default_rng([_ROBOSUITE_INIT_SEED, i]))
            for i in range(_N_ROBOSUITE_INIT_STATES)
        ]
    )


def robosuite_sample_state(
    rs_env: Any, env_class: str, base: NDArray[np.float64], rng: np.random.Generator
) -> NDArray[np.float64]:
    """One initial state drawn from ``rng`` the way the fixed ones are (from the flat state ``base``)."""
    sim = rs_env.sim
    sim.set_state_from_flattened(base)
    if env_class == "Lift":
        _place(rs_env, rs_env.cube, rng.uniform(-0.03, 0.03, 2), rng.uniform(0, 2 * np.pi))
    else:
        a = rng.uniform(-0.08, 0.08, 2)
        b = a
        while np.linalg.norm(a - b) < 0.07:
            b = rng.uniform(-0.08, 0.08, 2)
        _place(rs_env, rs_env.cubeA, a, rng.uniform(0, 2 * np.pi))
        _place(rs_env, rs_env.cubeB, b, rng.uniform(0, 2 * np.pi))
    sim.forward()
    return np.asarray(sim.get_state().flatten(), dtype=np.float64)


def _place(rs_env: Any, mj_obj: Any, xy: NDArray[np.float64], yaw: float) -> None:
    z = rs_env.table_offset[2] + mj_obj.size[2] + 0.001
    quat = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    rs_env.sim.data.set_joint_qpos(mj_obj.joints[0], np.concatenate([[xy[0], xy[1], z], quat]))
