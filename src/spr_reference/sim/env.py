"""One environment factory for robosuite ``lift``/``stack`` and LIBERO tasks.

Every task gives the same :class:`Observation` layout (policy camera image, optional wrist image,
proprioception, privileged object poses and the projected grip site) and takes the same action:
``[dx, dy, dz, dax, day, daz, grip]`` in ``[-1, 1]`` for robosuite 1.4's ``OSC_POSE`` controller
(deltas scaled by 0.05 m and 0.5 rad), ``grip`` -1 open, +1 close.

Images are rendered only when asked (``render=True``), in the orientation documented in
:mod:`spr_reference.sim.camera`.

Example:
    >>> env = make_env("lift", EnvConfig(image_size=64))  # doctest: +SKIP
    >>> obs = env.reset(0)  # doctest: +SKIP
    >>> obs.image.shape  # doctest: +SKIP
    (64, 64, 3)
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from spr_reference.sim._backend import libero_modules, robosuite
from spr_reference.sim.camera import CameraModel, ProjectedPoint, to_policy_image
from spr_reference.sim.geometry import Extents, geom_corners
from spr_reference.sim.observation import EnvConfig, Goal, ObjectPose, Observation
from spr_reference.sim.perturbations import PerturbationSet
from spr_reference.sim.tasks import TaskSpec, get_task, libero_init_states

__all__ = [
    "ACTION_DIM",
    "EnvConfig",
    "Goal",
    "ObjectPose",
    "Observation",
    "SimEnv",
    "make_env",
]

ACTION_DIM: Final = 7
_ROBOSUITE_INIT_SEED: Final = 20240607
_N_ROBOSUITE_INIT_STATES: Final = 50
_FIXTURE_SEED: Final = 0
_MODEL_SEED: Final = 0


@contextmanager
def _global_rng_seeded(seed: int) -> Iterator[None]:
    """Run robosuite/LIBERO code that draws from numpy's global RNG under a fixed seed, then
    give the caller's global RNG state back untouched."""
    saved = np.random.get_state()
    try:
        np.random.seed(seed)
        yield
    finally:
        np.random.set_state(saved)


ImageTransform = Callable[[NDArray[np.uint8]], NDArray[np.uint8]]


class SimEnv:
    """A harness environment: one task, cheap resets to fixed initial states, on-demand rendering.

    Build it with :func:`make_env`. ``reset(i)`` restores initial state ``i`` (LIBERO: the
    benchmark's 50 states; robosuite: 50 states drawn from a fixed seed) without rebuilding the
    model; ``step(action)`` never renders unless ``render=True``.
    """

    def __init__(self, task: TaskSpec, config: EnvConfig, raw: Any) -> None:
        self.task: Final = task
        self.config: Final = config
        self._raw = raw  # LIBERO ControlEnv or robosuite env
        self._rs = raw.env if task.family == "libero" else raw  # the robosuite MujocoEnv
        self.base_instruction: str = task.instruction
        self.instruction: str = self.base_instruction
        self._perturbations: PerturbationSet | None = None
        self._image_specs: list[tuple[Any, np.random.Generator]] = []
        self._step = 0
        self._fixture_pose: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._image_transforms: list[ImageTransform] = []
        self._init_states: NDArray[np.float64] | None = None
        self._object_bodies = self._find_object_bodies()
        self.goals: Final = self._find_goals()
        self._grip_site_id = self.sim.model.site_name2id(self.robot.gripper.important_sites["grip_site"])
        self._arm_qpos_idx = np.array(self.robot._ref_joint_pos_indexes)
        self._arm_qvel_idx = np.array(self.robot._ref_joint_vel_indexes)
        model = self.sim.model
        self._model_defaults = {
            name: np.array(getattr(model, name))
            for name in ("cam_pos", "cam_quat", "light_diffuse", "light_dir", "mat_rgba", "geom_rgba")
        }

    # -- structure -------------------------------------------------------------------------

    @property
    def sim(self) -> Any:
        """The robosuite ``MjSim`` (``.model``, ``.data``)."""
        return self._rs.sim

    @property
    def robot(self) -> Any:
        """The robosuite robot (a Panda)."""
        return self._rs.robots[0]

    @property
    def raw_env(self) -> Any:
        """The robosuite environment underneath (for LIBERO: the BDDL problem env)."""
        return self._rs

    @property
    def step_count(self) -> int:
        """Control steps since the last reset."""
        return self._step

    @property
    def object_names(self) -> tuple[str, ...]:
        """Names of the task objects whose poses observations carry."""
        return tuple(self._object_bodies)

    def settings(self) -> dict[str, Any]:
        """Task and env settings as a JSON-ready dict (for recordings)."""
        return {"task": self.task.to_dict(), "config": self.config.model_dump()}

    def settings_json(self) -> str:
        """:meth:`settings` as a JSON string."""
        return json.dumps(self.settings(), sort_keys=True)

    def _find_object_bodies(self) -> dict[str, int]:
        model = self.sim.model
        if self.task.family == "libero":
            bodies = {
                name: model.body_name2id(obj.root_body)
                for name, obj in {**self._rs.objects_dict, **self._rs.fixtures_dict}.items()
            }
        elif self.task.env_class == "Lift":
            bodies = {"cube": model.body_name2id(self._rs.cube.root_body)}
        else:
            bodies = {
                "cubeA": model.body_name2id(self._rs.cubeA.root_body),
                "cubeB": model.body_name2id(self._rs.cubeB.root_body),
            }
        return bodies

    def _find_goals(self) -> tuple[Goal, ...]:
        if self.task.family == "robosuite":
            if self.task.env_class == "Lift":
                return (Goal("lift", "cube", None),)
            return (Goal("on", "cubeA", "cubeB"),)
        goals = []
        for state in self._rs.parsed_problem["goal_state"]:
            relation = str(state[0]).lower()
            if relation in ("on", "in") and len(state) == 3:
                goals.append(Goal(relation, str(state[1]), str(state[2])))  # type: ignore[arg-type]
            else:
                goals.append(Goal("lift", "?", " ".join(map(str, state))))
        return tuple(goals)

    # -- state -------------------------------------------------------------------------------

    @property
    def num_init_states(self) -> int:
        """How many fixed initial states the task has."""
        return len(self.init_states)

    @property
    def init_states(self) -> NDArray[np.float64]:
        """The fixed initial states, ``(n, state_dim)`` flattened MuJoCo states."""
        if self._init_states is None:
            if self.task.family == "libero":
                self._init_states = np.asarray(libero_init_states(self.task), dtype=np.float64)
            else:
                self._init_states = self._make_robosuite_init_states()
        return self._init_states

    def _make_robosuite_init_states(self) -> NDArray[np.float64]:
        self._rs.reset()
        base = self.sim.get_state().flatten()
        states = []
        for i in range(_N_ROBOSUITE_INIT_STATES):
            rng = np.random.default_rng([_ROBOSUITE_INIT_SEED, i])
            self.sim.set_state_from_flattened(base)
            if self.task.env_class == "Lift":
                self._place("cube", rng.uniform(-0.03, 0.03, 2), rng.uniform(0, 2 * np.pi))
            else:
                a = rng.uniform(-0.08, 0.08, 2)
                b = a
                while np.linalg.norm(a - b) < 0.07:
                    b = rng.uniform(-0.08, 0.08, 2)
                self._place("cubeA", a, rng.uniform(0, 2 * np.pi))
                self._place("cubeB", b, rng.uniform(0, 2 * np.pi))
            self.sim.forward()
            states.append(self.sim.get_state().flatten())
        return np.stack(states)

    def _place(self, name: str, xy: NDArray[np.float64], yaw: float) -> None:
        obj = {"cube": "cube", "cubeA": "cubeA", "cubeB": "cubeB"}[name]
        mj_obj = getattr(self._rs, obj)
        z = self._rs.table_offset[2] + mj_obj.size[2] + 0.001
        quat = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
        self.sim.data.set_joint_qpos(mj_obj.joints[0], np.concatenate([[xy[0], xy[1], z], quat]))

    def get_state(self) -> NDArray[np.float64]:
        """The flattened MuJoCo state (time, qpos, qvel)."""
        return np.asarray(self.sim.get_state().flatten(), dtype=np.float64)

    def set_state(self, state: NDArray[np.float64]) -> None:
        """Restore a flattened MuJoCo state (as recorded) and refresh observables."""
        self.sim.set_state_from_flattened(np.asarray(state, dtype=np.float64))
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
        if self._fixture_pose is None:
            # LIBERO re-samples fixture poses (cabinets, stoves) at every reset from numpy's global
            # RNG, outside the saved MuJoCo state. Sample them once under a fixed seed (restoring
            # the caller's global RNG state) and reuse them, so episodes are bit-for-bit repeatable.
            with _global_rng_seeded(_FIXTURE_SEED):
                self._raw.reset()
            model = self.sim.model
            self._fixture_pose = (np.array(model.body_pos), np.array(model.body_quat))
            self._settle()
        self._raw.reset()
        self.sim.model.body_pos[...] = self._fixture_pose[0]
        self.sim.model.body_quat[...] = self._fixture_pose[1]
        if state is not None:
            self.set_state(state)
        self.robot.controller.reset_goal()
        self._apply_perturbations(int(init_state) if isinstance(init_state, (int, np.integer)) else 1_000_000)
        self._settle()
        self._step = 0
        return self.observe(render=render)

    def _settle(self) -> None:
        gripper = self.robot.gripper
        gripper.current_action = np.zeros(gripper.dof)  # robosuite never resets this command state
        idle = np.zeros(ACTION_DIM)
        idle[-1] = -1.0
        for _ in range(self.config.settle_steps):
            self._rs.step(idle)

    # -- perturbations ---------------------------------------------------------------------------

    @property
    def perturbations(self) -> PerturbationSet | None:
        """The perturbations applied at every reset, or ``None``."""
        return self._perturbations

    def set_perturbations(self, perturbations: PerturbationSet | None) -> None:
        """Apply ``perturbations`` from the next reset on (``None``: nominal)."""
        self._perturbations = perturbations

    def _restore_model(self) -> None:
        model = self.sim.model
        for name, value in self._model_defaults.items():
            getattr(model, name)[...] = value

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

    def movable_objects(self) -> tuple[str, ...]:
        """Objects with a free joint (those a layout perturbation or a fault can move)."""
        return tuple(name for name in self._object_bodies if self._is_free(name))

    def _is_free(self, name: str) -> bool:
        try:
            joints = self._mj_object(name).joints
        except (KeyError, AttributeError):
            return False
        if not joints:
            return False
        model = self.sim.model
        return int(model.jnt_type[model.joint_name2id(joints[-1])]) == 0  # mjJNT_FREE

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

    def check_success(self) -> bool:
        """The benchmark's own success check."""
        return bool(self._rs._check_success())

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
        context = getattr(self.sim, "_render_context_offscreen", None)
        if context is not None:
            # Several envs in one process each own a GL context; robosuite 1.4 makes a context
            # current only when it is created, so another env's context may be current.
            context.gl_ctx.make_current()
        raw = self.sim.render(camera_name=camera or self.config.camera, width=side, height=side)
        return to_policy_image(raw)

    def camera_model(self, camera: str | None = None) -> CameraModel:
        """The pinhole model of ``camera`` (default: the policy camera) at the current state."""
        return CameraModel.from_sim(self.sim, camera or self.config.camera)

    def project(self, point: NDArray[np.floating[Any]], size: int | None = None) -> ProjectedPoint:
        """Project a world point into the policy image (side ``size``, default the config's)."""
        side = size or self.config.image_size
        return self.camera_model().project(point, side, side)

    @property
    def grip_pos(self) -> NDArray[np.float64]:
        """World position of the grip site."""
        return np.array(self.sim.data.site_xpos[self._grip_site_id], dtype=np.float64)

    def object_pose(self, name: str) -> ObjectPose:
        """World pose of an object (or fixture) by name."""
        try:
            body = self._object_bodies[name]
        except KeyError:
            raise KeyError(
                f"unknown object {name!r} in task {self.task.name!r}; objects: {sorted(self._object_bodies)}"
            ) from None
        return ObjectPose(
            np.array(self.sim.data.body_xpos[body], dtype=np.float64),
            np.array(self.sim.data.body_xquat[body], dtype=np.float64),
        )

    def target_pos(self, target: str) -> NDArray[np.float64]:
        """World position of a goal target: an object, fixture or LIBERO region site."""
        if target in self._object_bodies:
            return self.object_pose(target).pos
        if self.task.family == "libero":
            state = self._rs.object_states_dict.get(target)
            if state is not None:
                return np.array(state.get_geom_state()["pos"], dtype=np.float64)
        raise KeyError(f"unknown goal target {target!r} in task {self.task.name!r}")

    def _mj_object(self, name: str) -> Any:
        if self.task.family == "libero":
            table = {**self._rs.objects_dict, **self._rs.fixtures_dict}
            if name not in table:
                raise KeyError(
                    f"unknown object {name!r} in task {self.task.name!r}; objects: {sorted(table)}"
                )
            return table[name]
        if name not in self._object_bodies:
            raise KeyError(
                f"unknown object {name!r} in task {self.task.name!r}; objects: {sorted(self._object_bodies)}"
            )
        return getattr(self._rs, name)

    def object_extents(self, name: str) -> Extents:
        """World-axis bounding box of an object's collision geoms (or of a region's parent)."""
        if self.task.family == "libero" and name not in self._object_bodies:
            site = self._rs.object_sites_dict.get(name)
            if site is None:
                raise KeyError(f"unknown object or region {name!r} in task {self.task.name!r}")
            pos = self.target_pos(name)
            parent = site.parent_name
            if parent in self._object_bodies:
                return self.object_extents(parent)
            half = np.array([0.02, 0.02, 0.0])
            return Extents.of(np.stack([pos - half, pos + half]))
        model = self.sim.model
        ids = [model.geom_name2id(g) for g in self._mj_object(name).contact_geoms]
        return Extents.of(geom_corners(self.sim, ids))

    @property
    def robot_base_pos(self) -> NDArray[np.float64]:
        """World position of the robot's base."""
        body = self.sim.model.body_name2id(self.robot.robot_model.root_body)
        return np.array(self.sim.data.body_xpos[body], dtype=np.float64)

    @property
    def grip_rotation(self) -> NDArray[np.float64]:
        """World rotation matrix of the grip site."""
        return np.array(self.sim.data.site_xmat[self._grip_site_id], dtype=np.float64).reshape(3, 3)

    def finger_axis(self) -> NDArray[np.float64]:
        """Unit vector from the right to the left finger pad (the closing axis), world frame."""
        model, data = self.sim.model, self.sim.data
        geoms = self.robot.gripper.important_geoms
        left = data.geom_xpos[model.geom_name2id(geoms["left_fingerpad"][0])]
        right = data.geom_xpos[model.geom_name2id(geoms["right_fingerpad"][0])]
        vec = np.asarray(left - right, dtype=np.float64)
        return vec / max(float(np.linalg.norm(vec)), 1e-9)

    def is_grasping(self, name: str) -> bool:
        """Whether both finger pads touch object ``name`` (robosuite's grasp check)."""
        return bool(self._rs._check_grasp(gripper=self.robot.gripper, object_geoms=self._mj_object(name)))

    def goal_done(self, goal: Goal) -> bool:
        """Whether one goal holds now (LIBERO: its BDDL predicate; robosuite: the task check)."""
        if self.task.family == "libero":
            return bool(self._rs._eval_predicate([goal.relation, goal.obj, goal.target]))
        return self.check_success()  # robosuite tasks have a single goal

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
            eef_quat=_mat2quat(self.sim.data.site_xmat[self._grip_site_id].reshape(3, 3)),
            gripper_qpos=np.array(qpos[self.robot._ref_gripper_joint_pos_indexes], dtype=np.float64),
            joint_pos=np.array(qpos[self._arm_qpos_idx], dtype=np.float64),
            objects={name: self.object_pose(name) for name in self._object_bodies},
            grip_pixel=self.camera_model().project(eef, side, side),
        )

    # -- low-level access for perturbations and faults ----------------------------------------

    @property
    def arm_qpos_index(self) -> NDArray[np.int64]:
        """Indices of the arm joints in ``qpos``."""
        return self._arm_qpos_idx

    @property
    def arm_qvel_index(self) -> NDArray[np.int64]:
        """Indices of the arm joints in ``qvel``."""
        return self._arm_qvel_idx

    def move_object(self, name: str, offset_xy: NDArray[np.float64], *, lift: float = 0.005) -> None:
        """Teleport a free object by a horizontal offset (slightly raised, at rest)."""
        obj = self._mj_object(name)
        if not self._is_free(name):
            raise ValueError(f"object {name!r} of task {self.task.name!r} has no free joint and cannot move")
        joint = obj.joints[-1]
        qpos = np.array(self.sim.data.get_joint_qpos(joint), dtype=np.float64)
        qpos[:2] += np.asarray(offset_xy, dtype=np.float64)[:2]
        qpos[2] += lift
        self.sim.data.set_joint_qpos(joint, qpos)
        self.sim.data.set_joint_qvel(joint, np.zeros(6))
        self.sim.forward()

    def close(self) -> None:
        """Release the simulator and renderer."""
        self._raw.close()

    def __enter__(self) -> SimEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _mat2quat(mat: NDArray[np.float64]) -> NDArray[np.float64]:
    from robosuite.utils.transform_utils import mat2quat

    return np.asarray(mat2quat(np.asarray(mat)), dtype=np.float64)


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


def make_env(task: str | TaskSpec, config: EnvConfig | None = None) -> SimEnv:
    """Build the harness environment of a task (``"lift"``, ``"stack"``, ``"libero_object/3"``...).

    Raises:
        UnknownTaskError: the task name is not in the registry (the message lists valid names).
        ImportError: the simulation extra is missing (the message gives the install command).
    """
    spec = get_task(task) if isinstance(task, str) else task
    cfg = config or EnvConfig()
    # Model construction samples object sizes (robosuite's cubes) from the global RNG: fix it, so
    # every process builds the same world and the same initial states.
    with _global_rng_seeded(_MODEL_SEED):
        raw = _libero_env(spec, cfg) if spec.family == "libero" else _robosuite_env(spec, cfg)
    return SimEnv(spec, cfg, raw)


def replace_config(config: EnvConfig, **changes: Any) -> EnvConfig:
    """A copy of ``config`` with ``changes`` applied (validated)."""
    return EnvConfig(**{**config.model_dump(), **changes})
