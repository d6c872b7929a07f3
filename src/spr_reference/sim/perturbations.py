"""Out-of-distribution perturbations: seeded, composable, JSON-serialisable specs.

Ours follow LIBERO-Plus' dimensions; LIBERO-PRO's own suites are plain tasks of the registry
(``libero_object_lan/3``, ``libero_spatial_swap/0``, ``libero_10_object/1``, ``libero_object_task/2``
and the distractor suites ``libero_object_with_mug/0``...).

==========================  ===============================================================
spec                        effect (applied at every reset, after the initial state)
==========================  ===============================================================
:class:`CameraPose`         policy camera rotated about a pivot on the table (yaw, pitch) and
                            moved along its line of sight (distance scale)
:class:`RobotInitJoints`    a random offset of fixed norm on the 7 arm joints
:class:`Lighting`           light intensity scaled, light direction tilted
:class:`SurfaceColor`       table / floor / walls tinted a random colour (texture kept)
:class:`ObjectLayout`       free objects shifted by up to ``shift`` metres
:class:`Paraphrase`         the instruction reworded (seeded choice among rewrites)
:class:`ImageNoise`         Gaussian pixel noise on the policy image
:class:`ImageBlur`          Gaussian blur of the policy image
==========================  ===============================================================

A :class:`PerturbationSet` composes specs with a seed; for a given seed and initial state every
reset yields the same state, image noise included.

Example:
    >>> pset = PerturbationSet(seed=3, items=[CameraPose(max_yaw_deg=10), ImageNoise(sigma=4)])
    >>> PerturbationSet.model_validate_json(pset.model_dump_json()) == pset
    True
"""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING, Annotated, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field
from scipy.ndimage import gaussian_filter
from scipy.spatial.transform import Rotation

if TYPE_CHECKING:
    from spr_reference.sim.env import SimEnv

__all__ = [
    "CameraPose",
    "ImageBlur",
    "ImageNoise",
    "Lighting",
    "ObjectLayout",
    "Paraphrase",
    "PerturbationSet",
    "PerturbationSpec",
    "RobotInitJoints",
    "SurfaceColor",
]


class _Spec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    touches_model: ClassVar[bool] = False

    def apply(self, env: SimEnv, rng: np.random.Generator) -> None:
        """Change the simulation (after the initial state is set). Default: nothing."""

    def instruction(self, text: str, rng: np.random.Generator) -> str:
        """Rewrite the instruction. Default: unchanged."""
        return text

    def image(self, image: NDArray[np.uint8], rng: np.random.Generator) -> NDArray[np.uint8]:
        """Alter one policy image. Default: unchanged."""
        return image


class CameraPose(_Spec):
    """Rotate the policy camera about a pivot where its line of sight meets the table.

    Yaw (about the vertical) and pitch (about the camera's horizontal axis) are drawn uniformly
    in ``[-max, max]`` degrees; the camera-to-pivot distance is scaled by a factor drawn in
    ``distance_scale``.
    """

    kind: Literal["camera_pose"] = "camera_pose"
    touches_model: ClassVar[bool] = True
    max_yaw_deg: float = Field(10.0, ge=0, le=90)
    max_pitch_deg: float = Field(5.0, ge=0, le=45)
    distance_scale: tuple[float, float] = (1.0, 1.0)

    def apply(self, env: SimEnv, rng: np.random.Generator) -> None:
        model, data = env.sim.model, env.sim.data
        cam = model.camera_name2id(env.config.camera)
        if int(model.cam_bodyid[cam]) != 0:
            raise ValueError(
                f"camera {env.config.camera!r} is not attached to the world body; cannot move it"
            )
        pos = np.array(data.cam_xpos[cam])
        rot = np.array(data.cam_xmat[cam]).reshape(3, 3)
        forward = -rot[:, 2]
        ground = float(np.mean([p.pos[2] for p in env.observe(render=False).objects.values()]))
        t = (ground - pos[2]) / forward[2] if abs(forward[2]) > 1e-6 else 1.0
        pivot = pos + forward * max(t, 0.1)
        yaw = math.radians(rng.uniform(-self.max_yaw_deg, self.max_yaw_deg))
        pitch = math.radians(rng.uniform(-self.max_pitch_deg, self.max_pitch_deg))
        scale = rng.uniform(*sorted(self.distance_scale))
        turn = Rotation.from_rotvec([0.0, 0.0, yaw]) * Rotation.from_rotvec(rot[:, 0] * pitch)
        new_pos = pivot + turn.apply(pos - pivot) * scale
        new_rot = turn.as_matrix() @ rot
        model.cam_pos[cam] = new_pos
        x, y, z, w = Rotation.from_matrix(new_rot).as_quat()
        model.cam_quat[cam] = [w, x, y, z]
        env.sim.forward()


class RobotInitJoints(_Spec):
    """Offset the arm's initial joints by a random direction of norm ``norm`` radians."""

    kind: Literal["robot_init_joints"] = "robot_init_joints"
    norm: float = Field(0.1, ge=0, le=1.0)

    def apply(self, env: SimEnv, rng: np.random.Generator) -> None:
        direction = rng.normal(size=len(env.arm_qpos_index))
        direction /= max(float(np.linalg.norm(direction)), 1e-12)
        data = env.sim.data
        data.qpos[env.arm_qpos_index] += self.norm * direction
        data.qvel[env.arm_qvel_index] = 0.0
        env.sim.forward()
        env.robot.controller.update(force=True)
        env.robot.controller.reset_goal()


class Lighting(_Spec):
    """Scale every light's diffuse intensity by a factor in ``intensity`` and tilt its direction
    by up to ``max_tilt_deg`` degrees."""

    kind: Literal["lighting"] = "lighting"
    touches_model: ClassVar[bool] = True
    intensity: tuple[float, float] = (0.4, 1.6)
    max_tilt_deg: float = Field(20.0, ge=0, le=90)

    def apply(self, env: SimEnv, rng: np.random.Generator) -> None:
        model = env.sim.model
        for i in range(model.nlight):
            model.light_diffuse[i] = np.clip(
                model.light_diffuse[i] * rng.uniform(*sorted(self.intensity)), 0, 1
            )
            axis = rng.normal(size=3)
            axis /= max(float(np.linalg.norm(axis)), 1e-12)
            tilt = math.radians(rng.uniform(0, self.max_tilt_deg))
            model.light_dir[i] = Rotation.from_rotvec(axis * tilt).apply(model.light_dir[i])


class SurfaceColor(_Spec):
    """Tint the materials of the table, floor or walls with a random colour (texture kept).

    ``surfaces`` picks geoms by name: ``"table"``, ``"floor"``, ``"wall"``.
    """

    kind: Literal["surface_color"] = "surface_color"
    touches_model: ClassVar[bool] = True
    surfaces: tuple[Literal["table", "floor", "wall"], ...] = ("table", "floor")
    strength: float = Field(0.7, ge=0, le=1)

    def apply(self, env: SimEnv, rng: np.random.Generator) -> None:
        model = env.sim.model
        for surface in self.surfaces:
            colour = rng.uniform(0.1, 1.0, size=3)
            for g in range(model.ngeom):
                name = model.geom_id2name(g) or ""
                if surface not in name:
                    continue
                tint = np.concatenate([(1 - self.strength) + self.strength * colour, [1.0]])
                mat = int(model.geom_matid[g])
                if mat >= 0:
                    model.mat_rgba[mat] = model.mat_rgba[mat] * tint
                else:
                    model.geom_rgba[g, :3] = model.geom_rgba[g, :3] * tint[:3]


class ObjectLayout(_Spec):
    """Shift free objects horizontally by a random offset of at most ``shift`` metres.

    ``objects="distractors"`` moves only the objects no goal mentions; ``"all"`` moves every one.
    """

    kind: Literal["object_layout"] = "object_layout"
    shift: float = Field(0.03, ge=0, le=0.2)
    objects: Literal["all", "distractors"] = "all"

    def apply(self, env: SimEnv, rng: np.random.Generator) -> None:
        named = {g.obj for g in env.goals} | {g.target for g in env.goals if g.target}
        for name in env.movable_objects():
            if self.objects == "distractors" and name in named:
                continue
            radius = self.shift * math.sqrt(rng.uniform())
            angle = rng.uniform(0, 2 * math.pi)
            env.move_object(name, np.array([radius * math.cos(angle), radius * math.sin(angle)]), lift=0.002)


_REWRITES: tuple[tuple[str, tuple[str, ...]], ...] = (
    (r"\bpick up\b", ("grab", "take", "pick up", "lift")),
    (r"\bplace it\b", ("put it", "set it", "place it", "drop it")),
    (r"\bput\b", ("place", "put", "set")),
    (r"\bin the basket\b", ("in the basket", "into the basket", "inside the basket")),
    (r"\bon the plate\b", ("on the plate", "onto the plate", "on top of the plate")),
)


class Paraphrase(_Spec):
    """Reword the instruction: each known phrase is replaced by a seeded choice of synonyms."""

    kind: Literal["paraphrase"] = "paraphrase"

    def instruction(self, text: str, rng: np.random.Generator) -> str:
        out = text
        for pattern, choices in _REWRITES:
            if re.search(pattern, out):
                out = re.sub(pattern, choices[int(rng.integers(len(choices)))], out)
        return out


class ImageNoise(_Spec):
    """Add Gaussian noise of standard deviation ``sigma`` (in 0..255 units) to the policy image."""

    kind: Literal["image_noise"] = "image_noise"
    sigma: float = Field(8.0, ge=0, le=128)

    def image(self, image: NDArray[np.uint8], rng: np.random.Generator) -> NDArray[np.uint8]:
        noisy = image.astype(np.float32) + rng.normal(0.0, self.sigma, size=image.shape).astype(np.float32)
        return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


class ImageBlur(_Spec):
    """Blur the policy image with a Gaussian of ``sigma`` pixels."""

    kind: Literal["image_blur"] = "image_blur"
    sigma: float = Field(1.0, ge=0, le=10)

    def image(self, image: NDArray[np.uint8], rng: np.random.Generator) -> NDArray[np.uint8]:
        blurred = gaussian_filter(image.astype(np.float32), sigma=(self.sigma, self.sigma, 0))
        return np.clip(np.rint(blurred), 0, 255).astype(np.uint8)


PerturbationSpec = Annotated[
    CameraPose
    | RobotInitJoints
    | Lighting
    | SurfaceColor
    | ObjectLayout
    | Paraphrase
    | ImageNoise
    | ImageBlur,
    Field(discriminator="kind"),
]
"""Any perturbation spec (discriminated by ``kind``)."""


class PerturbationSet(BaseModel):
    """Several perturbations with one seed; attach with ``env.set_perturbations(pset)``.

    At each reset to initial state ``i`` spec ``k`` gets the generator
    ``numpy.random.default_rng([seed, i, k])``; image specs keep drawing from theirs frame after
    frame, so an episode replays identically.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    seed: int = Field(0, ge=0)
    items: tuple[PerturbationSpec, ...] = ()

    def generators(self, episode_key: int) -> list[np.random.Generator]:
        """One generator per item for the episode keyed ``episode_key`` (the initial state)."""
        return [np.random.default_rng([self.seed, episode_key, k]) for k in range(len(self.items))]

    @property
    def touches_model(self) -> bool:
        """Whether some item edits the MuJoCo model (camera, lights, materials)."""
        return any(item.touches_model for item in self.items)
