"""The harness's data types: env settings, the observation layout, object poses and goals."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, field_validator

from spr_reference.sim.camera import ProjectedPoint

__all__ = ["MAX_RENDER_SAMPLES", "EnvConfig", "Goal", "ObjectPose", "Observation", "check_render_samples"]

MAX_RENDER_SAMPLES: Final = 16
"""The largest ``EnvConfig.render_samples`` (GL drivers offer at most 8 or 16 multisamples)."""


class EnvConfig(BaseModel):
    """Settings of a harness environment (frozen; JSON-serialisable).

    Args:
        image_size: side of the square policy (and wrist) image in pixels.
        camera: the policy camera.
        wrist: also render the wrist camera ``robot0_eye_in_hand``.
        control_freq: control steps per simulated second.
        settle_steps: no-op steps run inside ``reset`` so objects come to rest (LIBERO's initial
            states place objects slightly above their supports; its evaluations wait 10 steps).
        render_samples: multisamples per pixel of the offscreen frames (MuJoCo's
            ``vis.quality.offsamples``), or ``None`` (default): the model's own, 4 for every task,
            the frames the shipped models were trained on. Any other value **changes the pixels**
            (``0``: no anti-aliasing, about 1.7x cheaper frames on llvmpipe; see
            ``docs/performance.md``). The GL driver may round it (llvmpipe: any count above 0 is 4).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    image_size: int = Field(128, ge=16, le=1024)
    camera: str = "agentview"
    wrist: bool = False
    control_freq: int = Field(20, ge=1, le=500)
    settle_steps: int = Field(10, ge=0, le=100)
    render_samples: int | None = None

    @field_validator("render_samples", mode="before")
    @classmethod
    def _samples_in_range(cls, value: Any) -> int | None:
        return check_render_samples(value)


def check_render_samples(value: Any) -> int | None:
    """``value`` if it is a valid :attr:`EnvConfig.render_samples`, else a ``ValueError`` naming it.

    Example:
        >>> check_render_samples(0), check_render_samples(None)
        (0, None)
    """
    if value is None:
        return None
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= MAX_RENDER_SAMPLES:
        return value
    raise ValueError(
        f"render_samples must be None or an integer in [0, {MAX_RENDER_SAMPLES}], actual value: {value!r}"
    )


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

    @property
    def gripper_opening(self) -> float:
        """The distance between the fingers in metres: first finger joint minus second (the
        Panda's joints move in opposite directions; about 0.078 open, 0.002 closed on nothing)."""
        return float(self.gripper_qpos[0] - self.gripper_qpos[1])
