"""The harness's data types: env settings, the observation layout, object poses and goals."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from spr_reference.sim.camera import ProjectedPoint

__all__ = ["EnvConfig", "Goal", "ObjectPose", "Observation"]


class EnvConfig(BaseModel):
    """Settings of a harness environment (frozen; JSON-serialisable).

    Args:
        image_size: side of the square policy (and wrist) image in pixels.
        camera: the policy camera.
        wrist: also render the wrist camera ``robot0_eye_in_hand``.
        control_freq: control steps per simulated second.
        settle_steps: no-op steps run inside ``reset`` so objects come to rest (LIBERO's initial
            states place objects slightly above their supports; its evaluations wait 10 steps).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    image_size: int = Field(128, ge=16, le=1024)
    camera: str = "agentview"
    wrist: bool = False
    control_freq: int = Field(20, ge=1, le=500)
    settle_steps: int = Field(10, ge=0, le=100)


@dataclass(frozen=True, slots=True)
class ObjectPose:
    """World pose of one object: ``pos`` (3,), ``quat`` (4, w-x-y-z as MuJoCo stores it)."""

    pos: NDArray[np.float64]
    quat: NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Goal:
    """One pick-and-place goal of a task: put ``obj`` in/on ``target`` (``None``: just lift it)."""

    relation: Literal["on", "in", "lift"]
    obj: str
    target: str | None


@dataclass(frozen=True, slots=True)
class Observation:
    """What the harness returns at a step; the same layout for every task.

    Attributes:
        step: control steps since the reset.
        image: policy camera image ``(H, W, 3)`` uint8 in policy orientation, or ``None`` (not rendered).
        wrist_image: wrist camera image or ``None``.
        eef_pos: grip-site position ``(3,)`` (metres, world frame).
        eef_quat: end-effector quaternion ``(4,)`` (x-y-z-w, robosuite's convention).
        gripper_qpos: finger joint positions ``(2,)``.
        joint_pos: arm joint positions ``(7,)``.
        objects: privileged poses of the task's objects, by name (for experts, not policies).
        grip_pixel: the grip site projected into the policy image (check ``.visible``).
    """

    step: int
    image: NDArray[np.uint8] | None
    wrist_image: NDArray[np.uint8] | None
    eef_pos: NDArray[np.float64]
    eef_quat: NDArray[np.float64]
    gripper_qpos: NDArray[np.float64]
    joint_pos: NDArray[np.float64]
    objects: Mapping[str, ObjectPose]
    grip_pixel: ProjectedPoint

    @property
    def proprio(self) -> NDArray[np.float64]:
        """Proprioception vector: eef position, eef quaternion, finger positions (9,)."""
        return np.concatenate([self.eef_pos, self.eef_quat, self.gripper_qpos])
