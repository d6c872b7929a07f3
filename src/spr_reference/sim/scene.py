"""What is where in a harness scene: task objects, fixtures, goals, the robot's hand.

:class:`SceneQueries` holds the object and geometry queries of
:class:`~spr_reference.sim.env.SimEnv` (which inherits them); they read the current MuJoCo state
and never change it, except :meth:`SceneQueries.move_object` (used by layout perturbations and
faults).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from spr_reference.sim.geometry import Extents, geom_corners
from spr_reference.sim.observation import Goal, ObjectPose
from spr_reference.sim.tasks import TaskSpec

__all__ = ["SceneQueries", "find_goals", "find_object_bodies", "mat2quat"]


def find_object_bodies(task: TaskSpec, rs_env: Any) -> dict[str, int]:
    """Body ids of a task's objects and fixtures, by name (robosuite: the cubes)."""
    model = rs_env.sim.model
    if task.family == "libero":
        return {
            name: model.body_name2id(obj.root_body)
            for name, obj in {**rs_env.objects_dict, **rs_env.fixtures_dict}.items()
        }
    if task.env_class == "Lift":
        return {"cube": model.body_name2id(rs_env.cube.root_body)}
    return {
        "cubeA": model.body_name2id(rs_env.cubeA.root_body),
        "cubeB": model.body_name2id(rs_env.cubeB.root_body),
    }


def find_goals(task: TaskSpec, rs_env: Any) -> tuple[Goal, ...]:
    """A task's pick-and-place goals (LIBERO: from its BDDL goal state)."""
    if task.family == "robosuite":
        if task.env_class == "Lift":
            return (Goal("lift", "cube", None),)
        return (Goal("on", "cubeA", "cubeB"),)
    goals = []
    for state in rs_env.parsed_problem["goal_state"]:
        relation = str(state[0]).lower()
        if relation in ("on", "in") and len(state) == 3:
            goals.append(Goal(relation, str(state[1]), str(state[2])))  # type: ignore[arg-type]
        else:
            goals.append(Goal("lift", "?", " ".join(map(str, state))))
    return tuple(goals)


def mat2quat(mat: NDArray[np.float64]) -> NDArray[np.float64]:
    """A rotation matrix as robosuite's x-y-z-w quaternion."""
    from robosuite.utils.transform_utils import mat2quat as _mat2quat

    return np.asarray(_mat2quat(np.asarray(mat)), dtype=np.float64)


class SceneQueries:
    """Object and geometry queries over a robosuite env (``_rs``) and its task's objects."""

    _rs: Any
    _object_bodies: dict[str, int]
    _grip_site_id: int

    if TYPE_CHECKING:

        @property
        def task(self) -> TaskSpec:
            """The task (set by the subclass)."""

    @property
    def sim(self) -> Any:
        """The robosuite ``MjSim`` (``.model``, ``.data``)."""
        return self._rs.sim

    @property
    def robot(self) -> Any:
        """The robosuite robot (a Panda)."""
        return self._rs.robots[0]

    @property
    def object_names(self) -> tuple[str, ...]:
        """Names of the task objects whose poses observations carry."""
        return tuple(self._object_bodies)

    def body_id(self, name: str) -> int:
        """MuJoCo body id of a task object or fixture (its root body)."""
        try:
            return self._object_bodies[name]
        except KeyError:
            raise KeyError(
                f"unknown object {name!r} in task {self.task.name!r}; objects: {sorted(self._object_bodies)}"
            ) from None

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

    @property
    def grip_pos(self) -> NDArray[np.float64]:
        """World position of the grip site."""
        return np.array(self.sim.data.site_xpos[self._grip_site_id], dtype=np.float64)

    def object_pose(self, name: str) -> ObjectPose:
        """World pose of an object (or fixture) by name."""
        body = self.body_id(name)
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

    def check_success(self) -> bool:
        """The benchmark's own success check."""
        return bool(self._rs._check_success())

    def goal_done(self, goal: Goal) -> bool:
        """Whether one goal holds now (LIBERO: its BDDL predicate; robosuite: the task check)."""
        if self.task.family == "libero":
            return bool(self._rs._eval_predicate([goal.relation, goal.obj, goal.target]))
        return self.check_success()  # robosuite tasks have a single goal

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
