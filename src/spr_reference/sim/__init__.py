"""The simulation harness: LIBERO and robosuite tasks, camera projection, the scripted SPR
expert, perturbations, faults, recording and the closed-loop runner.

Names load lazily, so ``import spr_reference.sim`` is cheap and robosuite is imported (with
``MUJOCO_GL=egl`` unless set) only when an environment is built. Needs the ``sim`` extra:
``pip install -e ".[sim]"`` from a clone.

Example:
    >>> from spr_reference.sim import make_env, ScriptedExpert, run_episode  # doctest: +SKIP
    >>> env = make_env("libero_object/0")  # doctest: +SKIP
    >>> run_episode(env, ScriptedExpert(env), render=False).success  # doctest: +SKIP
    True
"""

from __future__ import annotations

from spr_reference._lazy import lazy_exports

_EXPORTS = {
    "BlockArm": "faults",
    "CameraModel": "camera",
    "CameraPose": "perturbations",
    "Demo": "demo_format",
    "DemoFile": "demo_format",
    "DemoFileError": "demo_format",
    "DemoRecorder": "recording",
    "DemoWriter": "recording",
    "Distractor": "perturbations",
    "DropObject": "faults",
    "EXPERT_TASKS": "tasks",
    "EnvConfig": "observation",
    "EpisodeResult": "runner",
    "ExpertConfig": "expert",
    "FaultSpecAdapter": "faults",
    "GRID_SIZE": "camera",
    "IMAGE_ORIENTATION": "camera",
    "ImageBlur": "perturbations",
    "ImageNoise": "perturbations",
    "KnockObject": "faults",
    "Lighting": "perturbations",
    "ObjectLayout": "perturbations",
    "Observation": "observation",
    "Paraphrase": "perturbations",
    "PerturbationSet": "perturbations",
    "PolicyOutput": "expert",
    "ProjectedPoint": "camera",
    "PushArm": "faults",
    "QueryRecord": "runner",
    "REWIND_INSTRUCTION": "expert",
    "RobotInitJoints": "perturbations",
    "ScriptedExpert": "expert",
    "SimEnv": "env",
    "SurfaceColor": "perturbations",
    "SurfaceTexture": "perturbations",
    "TaskSpec": "tasks",
    "Trigger": "faults",
    "UnknownTaskError": "tasks",
    "get_task": "tasks",
    "make_env": "env",
    "read_demos": "demo_format",
    "render_with_depth": "camera",
    "run_episode": "runner",
    "to_policy_image": "camera",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
