"""One environment for robosuite ``lift``/``stack`` and LIBERO tasks.

Every task gives the same :class:`Observation` layout (policy camera image, optional wrist image,
proprioception, privileged object poses and the projected grip site) and takes the same action:
``[dx, dy, dz, dax, day, daz, grip]`` in ``[-1, 1]`` for robosuite 1.4's ``OSC_POSE`` controller
(deltas scaled by 0.05 m and 0.5 rad), ``grip`` -1 open, +1 close.

Images are rendered only when asked (``render=True``), in the orientation documented in
:mod:`spr_reference.sim.camera`. The simulators are built in :mod:`spr_reference.sim.build`; the
object and geometry queries live in :mod:`spr_reference.sim.scene`.

Over 400 lines: the reset, the perturbations, stepping and the observation share one env's state
(the step count, the fixture poses, the home pose, the image transforms); its queries and edits
already live in :mod:`~spr_reference.sim.scene` and :mod:`~spr_reference.sim.edits`.

Example:
    >>> env = make_env("lift", EnvConfig(image_size=64))  # doctest: +SKIP
    >>> obs = env.reset(0)  # doctest: +SKIP
    >>> obs.image.shape  # doctest: +SKIP
    (64, 64, 3)
"""

from __future__ import annotations

import atexit
import json
import weakref
from collections.abc import Callable, Sequence
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from spr_reference.sim.build import (
    build_raw_env,
    global_rng_seeded,
    robosuite_init_states,
    robosuite_sample_state,
)
from spr_reference.sim.camera import CameraModel, ProjectedPoint, free_render_context, to_policy_image
from spr_reference.sim.edits import SceneEdits
from spr_reference.sim.fixture_frames import reset_with_fixtures_at_origin
from spr_reference.sim.frames import render_raw, set_offscreen_samples
from spr_reference.sim.model_edits import ModelEdits
from spr_reference.sim.observation import EnvConfig, Goal, ObjectPose, Observation
from spr_reference.sim.perturbable import ModelExtension, Perturbations
from spr_reference.sim.scene import find_goals, find_object_bodies, mat2quat
from spr_reference.sim.tasks import TaskSpec, get_task, libero_init_states

__all__ = [
    "ACTION_DIM",
    "EnvConfig",
    "Goal",
    "ObjectPose",
    "Observation",
    "SimEnv",
    "make_env",
    "replace_config",
]

ACTION_DIM: Final = 7
_FIXTURE_SEED: Final = 0
# Fresh initial states (training data) draw from seeds disjoint from every fixed-state seed.
_FRESH_STATE_SEED: Final = 771_203
_global_rng_seeded = global_rng_seeded  # the name earlier releases exported from here

ImageTransform = Callable[[NDArray[np.uint8]], NDArray[np.uint8]]


class SimEnv(SceneEdits):
    """A harness environment: one task, cheap resets to fixed initial states, on-demand rendering.

    Build it with :func:`make_env`. ``reset(i)`` restores initial state ``i`` (LIBERO: the
    benchmark's 50 states; robosuite: 50 states drawn from a fixed seed) without rebuilding the
    model; ``step(action)`` never renders unless ``render=True``. Attaching perturbations with a
    model extension (a :class:`~spr_reference.conditions.perturbations.Distractor`) rebuilds the
    model once with the extra objects; the initial states (of the base layout) are then mapped
    onto it by joint name. Perturbations and faults act on it through
    :class:`~spr_reference.sim.perturbable.PerturbationTarget`.
    """

    def __init__(self, task: TaskSpec, config: EnvConfig, raw: Any) -> None:
        self.task: Final = task
        self.config: Final = config
        self._raw = raw  # LIBERO ControlEnv or robosuite env
        self._rs = raw.env if task.family == "libero" else raw  # the robosuite MujocoEnv
        self.base_instruction: str = task.instruction
        self.instruction: str = self.base_instruction
        self._perturbations: Perturbations | None = None
        self._image_specs: list[tuple[Any, np.random.Generator]] = []
        self._step = 0
        self._home: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._fixture_pose: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._image_transforms: list[ImageTransform] = []
        self._init_states: NDArray[np.float64] | None = None
        self._edits: Final = ModelEdits(self.sim)
        self._closes_at_exit = False
        self._closed = False
        self._apply_render_samples()
        self._bind_model()
        self.goals: Final = find_goals(task, self._rs)

    def _apply_render_samples(self) -> None:
        """Give the current model the config's multisample count (``None``: leave it untouched)."""
        if self.config.render_samples is not None:
            set_offscreen_samples(self.sim, self.config.render_samples)

    def _bind_model(self) -> None:
        """Look up ids and defaults in the current model (after construction or a rebuild)."""
        self._object_bodies = find_object_bodies(self.task, self._rs)
        self._grip_site_id = self.sim.model.site_name2id(self.robot.gripper.important_sites["grip_site"])
        self._arm_qpos_idx = np.array(self.robot._ref_joint_pos_indexes)
        self._arm_qvel_idx = np.array(self.robot._ref_joint_vel_indexes)

    # -- structure -------------------------------------------------------------------------

    @property
    def raw_env(self) -> Any:
        """The robosuite environment underneath (for LIBERO: the BDDL problem env)."""
        return self._rs

    @property
    def step_count(self) -> int:
        """Control steps since the last reset."""
        return self._step

    @property
    def home_pose(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The grip site's position and rotation matrix at the start of the episode of the last
        reset, as it would be without its perturbations: the arm's pose at step 0 (after the
        reset's settling steps); under ``robot-init``, the pose without the offset, measured by
        settling the unperturbed reset first and putting everything back.

        Raises:
            RuntimeError: before the first :meth:`reset`.
        """
        if self._home is None:
            raise RuntimeError("home_pose is known after the first reset(); call env.reset() first")
        return self._home[0].copy(), self._home[1].copy()

    def settings(self) -> dict[str, Any]:
        """Task, env settings and perturbations as a JSON-ready dict (for recordings).

        ``state_dim`` is the length of :meth:`get_state` (larger with distractors in the model).
        """
        pset = self._perturbations
        return {
            "task": self.task.to_dict(),
            "config": self.config.model_dump(),
            "perturbations": None if pset is None else pset.model_dump(mode="json"),
            "state_dim": int(1 + self.sim.model.nq + self.sim.model.nv),
        }

    def settings_json(self) -> str:
        """:meth:`settings` as a JSON string."""
        return json.dumps(self.settings(), sort_keys=True)

    # -- state -------------------------------------------------------------------------------

    @property
    def num_init_states(self) -> int:
        """How many fixed initial states the task has."""
        return len(self.init_states)

    @property
    def init_states(self) -> NDArray[np.float64]:
        """The fixed initial states of the base layout, ``(n, state_dim)`` flattened MuJoCo states
        (without distractors: :meth:`reset` maps them onto a model with some)."""
        if self._init_states is None:
            if self.task.family == "libero":
                self._init_states = np.asarray(libero_init_states(self.task), dtype=np.float64)
            else:
                self._init_states = robosuite_init_states(self._rs, str(self.task.env_class))
        return self._init_states

    def sample_init_state(self, seed: int) -> NDArray[np.float64]:
        """A fresh initial state drawn by the task's own placement sampler, seeded by ``seed``.

        LIBERO: its placement sampler (run under a seeded global RNG, the caller's RNG state
        restored); robosuite: the fixed states' distribution from another seed. Never one of the
        fixed evaluation states, so demos collected from these keep the benchmark's states held
        out. The same ``seed`` gives the same state in every process.
        """
        if seed < 0:
            raise ValueError(f"seed must be >= 0, actual value: {seed}")
        _ = self.init_states  # the fixed states are made first, from the unedited model
        self._restore_model()
        if self.task.family != "libero":
            with global_rng_seeded(_FRESH_STATE_SEED):
                self._raw.reset()
            base = self.get_state()
            rng = np.random.default_rng([_FRESH_STATE_SEED, seed])
            return robosuite_sample_state(self._rs, str(self.task.env_class), base, rng)
        self._sample_fixture_pose()
        with global_rng_seeded(_FRESH_STATE_SEED + seed):  # objects on fixtures: see fixture_frames
            reset_with_fixtures_at_origin(self._rs, self._raw.reset, self._apply_fixture_pose)
        self.sim.forward()
        return self.get_state()

    def get_state(self) -> NDArray[np.float64]:
        """The flattened MuJoCo state (time, qpos, qvel)."""
        return np.asarray(self.sim.get_state().flatten(), dtype=np.float64)

    def set_state(self, state: NDArray[np.float64]) -> None:
        """Restore a flattened MuJoCo state (as recorded, or of the base layout: with distractors
        in the model their joints are then left where they are) and refresh observables."""
        flat = self._edits.expand(np.asarray(state, dtype=np.float64), self.get_state())
        self.sim.set_state_from_flattened(flat)
        self.sim.forward()
        if self.task.family == "libero":
            self._rs._post_process()
        self._rs._update_observables(force=True)

    def reset(self, init_state: int | NDArray[np.float64] | None = 0, *, render: bool = True) -> Observation:
        """Reset to an initial state: an index into :attr:`init_states`, a flat state, or ``None``
        (the env's own random reset, robosuite's global RNG: avoid for reproducible work).

        The model is never rebuilt (``hard_reset=False``), so a reset takes milliseconds
        (LIBERO: its reset also re-samples placements, then the fixed state overrides them).
        """
        if isinstance(init_state, (int, np.integer)):
            n = self.num_init_states
            if not 0 <= int(init_state) < n:
                raise IndexError(
                    f"init_state of task {self.task.name!r} must be in [0, {n - 1}], "
                    f"actual value: {init_state}"
                )
            state: NDArray[np.float64] | None = self.init_states[int(init_state)]
        else:
            state = None if init_state is None else np.asarray(init_state, dtype=np.float64)
        self._restore_model()
        self._sample_fixture_pose()
        self._raw.reset()
        self._apply_fixture_pose()
        if state is not None:
            self.set_state(state)
        self.robot.controller.reset_goal()
        pset = self._perturbations
        moves_arm = pset is not None and any(getattr(spec, "moves_arm", False) for spec in pset.items)
        self._home = self._unperturbed_start() if moves_arm else None
        self._apply_perturbations(int(init_state) if isinstance(init_state, (int, np.integer)) else 1_000_000)
        self._settle()
        if self._home is None:
            self._home = (self.grip_pos, self.grip_rotation)
        self._step = 0
        return self.observe(render=render)

    def _sample_fixture_pose(self) -> None:
        if self._fixture_pose is not None:
            return
        # LIBERO re-samples fixture poses (cabinets, stoves) at every reset from numpy's global
        # RNG, outside the saved MuJoCo state. Sample them once under a fixed seed (restoring
        # the caller's global RNG state) and reuse them, so episodes are bit-for-bit repeatable.
        with global_rng_seeded(_FIXTURE_SEED):
            self._raw.reset()
        model = self.sim.model
        self._fixture_pose = (np.array(model.body_pos), np.array(model.body_quat))
        self._settle()

    def _apply_fixture_pose(self) -> None:
        if self._fixture_pose is not None:
            self._edits.set_body_poses(self.sim.model, *self._fixture_pose)

    def _unperturbed_start(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The grip site's pose after the settle of this reset without its perturbations; then the
        simulator (all of MuJoCo's data, the solver's warm start included), the controller, the
        gripper command and the env's counters are put back as they were, so the episode that
        follows is the same step for step as without this measurement."""
        import mujoco

        model, data = self.sim.model._model, self.sim.data._data
        saved = mujoco.MjData(model)
        mujoco.mj_copyData(saved, model, data)
        controller, gripper = self.robot.controller, self.robot.gripper
        kept = {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in vars(controller).items()}
        command = np.array(gripper.current_action, copy=True)
        counters = (self._rs.timestep, self._rs.cur_time, self._rs.done)
        self._settle()
        start = (self.grip_pos, self.grip_rotation)
        mujoco.mj_copyData(data, model, saved)
        vars(controller).update(kept)
        gripper.current_action = command
        self._rs.timestep, self._rs.cur_time, self._rs.done = counters
        self._rs._update_observables(force=True)
        return start

    def _settle(self) -> None:
        gripper = self.robot.gripper
        gripper.current_action = np.zeros(gripper.dof)  # robosuite never resets this command state
        idle = np.zeros(ACTION_DIM)
        idle[-1] = -1.0
        for _ in range(self.config.settle_steps):
            self._rs.step(idle)

    # -- perturbations ---------------------------------------------------------------------------

    @property
    def perturbations(self) -> Perturbations | None:
        """The perturbations applied at every reset, or ``None``."""
        return self._perturbations

    def set_perturbations(self, perturbations: Perturbations | None) -> None:
        """Apply ``perturbations`` (a ``PerturbationSet``) from the next reset on (``None``: nominal).

        A set whose model extension (a :class:`~spr_reference.conditions.perturbations.Distractor`)
        differs in its ``model_key`` (shape, size, count, friction, density) from the model's
        rebuilds the model from its MJCF with those objects (about a second; LIBERO: a few); a set
        without one rebuilds the base model.
        """
        wanted = None if perturbations is None else perturbations.extension
        if self._edits.needs_rebuild(wanted):
            self._rebuild(wanted)
        self._perturbations = perturbations

    def _rebuild(self, extension: ModelExtension | None) -> None:
        _ = self.init_states  # made in (and for) the base model, before any edit
        self._sample_fixture_pose()
        self._edits.rebuild(self._rs, extension)
        self._apply_render_samples()  # the rebuilt model and renderer have the MJCF's count
        self._bind_model()
        if not self._closes_at_exit:
            # The new GL context would otherwise be freed after robosuite's atexit eglTerminate.
            atexit.register(_close_at_exit, weakref.ref(self))
            self._closes_at_exit = True

    def _restore_model(self) -> None:
        self._edits.restore(self.sim)

    def _apply_perturbations(self, episode_key: int) -> None:
        self.instruction = self.base_instruction
        self._image_specs = []
        pset = self._perturbations
        if pset is None:
            return
        for spec, rng in zip(pset.items, pset.generators(episode_key), strict=True):
            spec.apply(self, rng)
            self.instruction = spec.instruction(self.instruction, rng)
            self._image_specs.append((spec, rng))

    # -- acting -------------------------------------------------------------------------------

    def step(
        self, action: Sequence[float] | NDArray[np.floating[Any]], *, render: bool = False
    ) -> Observation:
        """Apply one 7-D action (clipped to ``[-1, 1]``); render only if ``render``."""
        act = np.asarray(action, dtype=np.float64).reshape(-1)
        if act.shape != (ACTION_DIM,):
            raise ValueError(f"action must have {ACTION_DIM} values, actual shape: {act.shape}")
        if not np.all(np.isfinite(act)):
            raise ValueError(f"action must be finite, actual value: {act.tolist()}")
        self._rs.step(np.clip(act, -1.0, 1.0))
        # After mj_step the positions (site_xpos...) lag the integrated qpos by one substep;
        # recompute them so observations match the saved state exactly (physics is unchanged).
        self.sim.forward()
        self._step += 1
        return self.observe(render=render)

    # -- observing ----------------------------------------------------------------------------

    def add_image_transform(self, transform: ImageTransform) -> None:
        """Apply ``transform`` to every policy image after rendering (sensor perturbations)."""
        self._image_transforms.append(transform)

    def clear_image_transforms(self) -> None:
        """Drop all image transforms."""
        self._image_transforms.clear()

    def render(self, camera: str | None = None, size: int | None = None) -> NDArray[np.uint8]:
        """Render ``camera`` (default: the policy camera) in policy orientation, untransformed."""
        side = size or self.config.image_size
        # In this env's own GL context, geoms outside the view left out (bit-identical pixels).
        return to_policy_image(render_raw(self.sim, camera or self.config.camera, side, side))

    def camera_model(self, camera: str | None = None) -> CameraModel:
        """The pinhole model of ``camera`` (default: the policy camera) at the current state."""
        return CameraModel.from_sim(self.sim, camera or self.config.camera)

    def project(self, point: NDArray[np.floating[Any]], size: int | None = None) -> ProjectedPoint:
        """Project a world point into the policy image (side ``size``, default the config's)."""
        side = size or self.config.image_size
        return self.camera_model().project(point, side, side)

    def observe(self, *, render: bool = True) -> Observation:
        """The current observation; images only when ``render``."""
        image = wrist = None
        if render:
            image = self.render()
            for spec, rng in self._image_specs:
                image = spec.image(image, rng)
            for transform in self._image_transforms:
                image = transform(image)
            if self.config.wrist:
                wrist = self.render("robot0_eye_in_hand")
        side = self.config.image_size
        eef = self.grip_pos
        qpos = self.sim.data.qpos
        return Observation(
            step=self._step,
            image=image,
            wrist_image=wrist,
            eef_pos=eef,
            eef_quat=mat2quat(self.sim.data.site_xmat[self._grip_site_id].reshape(3, 3)),
            gripper_qpos=np.array(qpos[self.robot._ref_gripper_joint_pos_indexes], dtype=np.float64),
            joint_pos=np.array(qpos[self._arm_qpos_idx], dtype=np.float64),
            objects={name: self.object_pose(name) for name in self._object_bodies},
            grip_pixel=self.camera_model().project(eef, side, side),
        )

    def close(self) -> None:
        """Release the simulator and renderer (once; later calls do nothing)."""
        if not self._closed:
            self._closed = True
            free_render_context(self.sim)  # in its own GL context, not another env's
            self._raw.close()

    def __enter__(self) -> SimEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _close_at_exit(ref: weakref.ref[SimEnv]) -> None:
    env = ref()
    if env is not None:
        env.close()


def make_env(task: str | TaskSpec, config: EnvConfig | None = None) -> SimEnv:
    """Build the harness environment of a task (``"lift"``, ``"stack"``, ``"libero_object/3"``...).

    Raises:
        UnknownTaskError: the task name is not in the registry (the message lists valid names).
        ImportError: the simulation extra is missing (the message gives the install command).
    """
    spec = get_task(task) if isinstance(task, str) else task
    cfg = config or EnvConfig()
    # Model construction samples object sizes (robosuite's cubes) from the global RNG: it runs
    # under a fixed seed, so every process builds the same world and the same initial states.
    return SimEnv(spec, cfg, build_raw_env(spec, cfg))


def replace_config(config: EnvConfig, **changes: Any) -> EnvConfig:
    """A copy of ``config`` with ``changes`` applied (validated)."""
    return EnvConfig(**{**config.model_dump(), **changes})
