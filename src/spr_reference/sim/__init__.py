"""The simulation harness: LIBERO and robosuite tasks, one environment class, camera projection.

It owns building and resetting the simulators, observing (images rendered only when asked),
projecting points into the policy image, and the bookkeeping that undoes model edits. It knows
nothing of experts, perturbations, demo files or the closed loop: those packages import it
(:mod:`spr_reference.expert`, :mod:`spr_reference.conditions`, :mod:`spr_reference.demos`,
:mod:`spr_reference.loop`); a perturbation sees the env only through
:class:`~spr_reference.sim.perturbable.PerturbationTarget`.

Names load lazily, so ``import spr_reference.sim`` is cheap and robosuite is imported (with
``MUJOCO_GL=egl`` unless set) only when an environment is built. Needs the ``sim`` extra:
``pip install -e ".[sim]"`` from a clone.

Example:
    >>> from spr_reference.sim import make_env  # doctest: +SKIP
    >>> env = make_env("libero_object/0")  # doctest: +SKIP
    >>> env.reset(0, render=False).eef_pos.shape  # doctest: +SKIP
    (3,)
"""

from __future__ import annotations

from spr_reference._lazy import lazy_exports

_EXPORTS = {
    "CameraModel": "camera",
    "EXPERT_TASKS": "tasks",
    "EnvConfig": "observation",
    "GRID_SIZE": "camera",
    "Goal": "observation",
    "IMAGE_ORIENTATION": "camera",
    "ModelExtension": "perturbable",
    "ObjectPose": "observation",
    "Observation": "observation",
    "Perturbation": "perturbable",
    "PerturbationTarget": "perturbable",
    "Perturbations": "perturbable",
    "ProjectedPoint": "camera",
    "SimEnv": "env",
    "TaskSpec": "tasks",
    "UnknownTaskError": "tasks",
    "get_task": "tasks",
    "make_env": "env",
    "render_with_depth": "camera",
    "to_policy_image": "camera",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
