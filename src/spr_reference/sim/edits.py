"""The scene edits a perturbation or a fault may make: the writing half of
:class:`~spr_reference.sim.perturbable.PerturbationTarget`.

:class:`SceneEdits` is a base of :class:`~spr_reference.sim.env.SimEnv`, beside the read-only
queries it extends (:class:`~spr_reference.sim.scene.SceneQueries`). Each method is one named edit
of the MuJoCo model or state; the in-place model edits (camera, lights, materials, geom sizes and
masses) touch only fields :data:`~spr_reference.sim.model_edits.MODEL_FIELDS` restores at every
reset.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spr_reference.sim.model_edits import ModelEdits
from spr_reference.sim.observation import ObjectPose
from spr_reference.sim.scene import SceneQueries
from spr_reference.sim.textures import surface_textures

__all__ = ["SceneEdits"]


class SceneEdits(SceneQueries):
    """Named edits of the scene over a robosuite env (``_rs``), for perturbations and faults."""

    _arm_qpos_idx: NDArray[np.int64]
    _arm_qvel_idx: NDArray[np.int64]
    _edits: ModelEdits

    @property
    def distractors(self) -> tuple[str, ...]:
        """Root bodies of the distractor objects in the model (none without a distractor)."""
        return self._edits.distractor_bodies

    def distractor_pose(self, k: int = 0) -> ObjectPose:
        """World pose of distractor ``k``."""
        if not 0 <= k < len(self.distractors):
            raise IndexError(
                f"distractor index must be in [0, {len(self.distractors) - 1}], actual value: {k}"
            )
        body = self.sim.model.body_name2id(self.distractors[k])
        data = self.sim.data
        return ObjectPose(np.array(data.body_xpos[body]), np.array(data.body_xquat[body]))

    @property
    def arm_qpos_index(self) -> NDArray[np.int64]:
        """Indices of the arm joints in ``qpos``."""
        return self._arm_qpos_idx

    @property
    def arm_qvel_index(self) -> NDArray[np.int64]:
        """Indices of the arm joints in ``qvel``."""
        return self._arm_qvel_idx

    def forward(self) -> None:
        """Recompute positions from the state (after an edit)."""
        self.sim.forward()

    def ray_down(self, xy: NDArray[np.float64], top: float, exclude: int = -1) -> tuple[float, int]:
        """Height and geom of the first surface below ``(x, y, top)`` (``-inf``, -1: none);
        body ``exclude`` is ignored."""
        import math

        import mujoco

        m, d = self.sim.model._model, self.sim.data._data
        geom = np.array([-1], dtype=np.int32)
        dist = mujoco.mj_ray(
            m, d, np.array([xy[0], xy[1], top]), np.array([0.0, 0.0, -1.0]), None, 1, exclude, geom
        )
        return (top - dist if dist >= 0 else -math.inf), int(geom[0])

    # -- model edits (undone at the next reset) -----------------------------------------------------

    def camera_pose(self, camera: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """World position and rotation matrix of a camera attached to the world body.

        Raises:
            ValueError: the camera hangs on another body (it cannot be moved on its own).
        """
        model, data = self.sim.model, self.sim.data
        cam = model.camera_name2id(camera)
        if int(model.cam_bodyid[cam]) != 0:
            raise ValueError(f"camera {camera!r} is not attached to the world body; cannot move it")
        return np.array(data.cam_xpos[cam]), np.array(data.cam_xmat[cam]).reshape(3, 3)

    def set_camera_pose(self, camera: str, pos: NDArray[np.float64], quat_wxyz: Sequence[float]) -> None:
        """Move a world-attached camera (position, quaternion ``w, x, y, z``)."""
        model = self.sim.model
        cam = model.camera_name2id(camera)
        model.cam_pos[cam] = pos
        model.cam_quat[cam] = list(quat_wxyz)
        self.sim.forward()

    @property
    def num_lights(self) -> int:
        """How many lights the model has."""
        return int(self.sim.model.nlight)

    def light(self, index: int) -> tuple[NDArray[Any], NDArray[Any]]:
        """Diffuse colour and direction of light ``index`` (copies)."""
        model = self.sim.model
        return np.array(model.light_diffuse[index]), np.array(model.light_dir[index])

    def set_light(self, index: int, diffuse: NDArray[Any], direction: NDArray[Any]) -> None:
        """Set the diffuse colour and direction of light ``index``."""
        model = self.sim.model
        model.light_diffuse[index] = diffuse
        model.light_dir[index] = direction

    def tint_surface(self, surface: str, rgba: NDArray[np.float64]) -> None:
        """Multiply by ``rgba`` the material (else the colour) of every geom named like ``surface``."""
        model = self.sim.model
        for g in range(model.ngeom):
            name = model.geom_id2name(g) or ""
            if surface not in name:
                continue
            mat = int(model.geom_matid[g])
            if mat >= 0:
                model.mat_rgba[mat] = model.mat_rgba[mat] * rgba
            else:
                model.geom_rgba[g, :3] = model.geom_rgba[g, :3] * rgba[:3]

    def texture_shape(self, texid: int) -> tuple[int, int, int]:
        """``(height, width, channels)`` of texture ``texid`` of the model."""
        return self._edits.textures.shape(self.sim, texid)

    def write_texture(self, texid: int, image: NDArray[np.uint8]) -> None:
        """Overwrite texture ``texid`` with an RGB image (and upload it); undone at the next reset."""
        self._edits.textures.write(self.sim, texid, image)

    def surface_textures(self, surface: str) -> list[int]:
        """Ids of the colour textures of the surfaces named like ``surface`` (see
        :func:`~spr_reference.sim.textures.surface_textures`)."""
        return surface_textures(self.sim.model, surface)

    def scale_body(self, body: str, geoms: Sequence[str], scale: float, rgba: NDArray[np.float64]) -> None:
        """Scale a body's geoms ``geoms`` by ``scale`` (mass by its cube, inertia by its fifth
        power) and colour them ``rgba``."""
        model = self.sim.model
        b = model.body_name2id(body)
        for g in (model.geom_name2id(name) for name in geoms):
            model.geom_size[g] = model.geom_size[g] * scale
            model.geom_rbound[g] = model.geom_rbound[g] * scale
            model.geom_aabb[g] = model.geom_aabb[g] * scale
            model.geom_rgba[g] = rgba
        model.body_mass[b] = model.body_mass[b] * scale**3
        model.body_inertia[b] = model.body_inertia[b] * scale**5

    # -- state edits --------------------------------------------------------------------------------

    def set_free_joint(self, joint: str, qpos: NDArray[np.float64]) -> None:
        """Put the body of free joint ``joint`` at pose ``qpos`` (position, quaternion), at rest."""
        self.sim.data.set_joint_qpos(joint, qpos)
        self.sim.data.set_joint_qvel(joint, np.zeros(6))

    def arm_joints(self) -> NDArray[np.float64]:
        """The arm's joint positions (a copy)."""
        return np.array(self.sim.data.qpos[self._arm_qpos_idx])

    def set_arm_joints(self, qpos: NDArray[np.float64], *, reset_controller: bool) -> None:
        """Put the arm at joint positions ``qpos``, at rest; with ``reset_controller`` the
        controller takes the new pose as its goal (an initial-state change, not a push)."""
        data = self.sim.data
        data.qpos[self._arm_qpos_idx] = qpos
        data.qvel[self._arm_qvel_idx] = 0.0
        self.sim.forward()
        if reset_controller:
            self.robot.controller.update(force=True)
            self.robot.controller.reset_goal()

    def push_hand(self, force: NDArray[np.float64]) -> None:
        """Apply an external force (world frame, newtons) to the hand until changed."""
        body = self.sim.model.body_name2id(self.robot.robot_model.eef_name)
        self.sim.data.xfrc_applied[body, :3] = force
