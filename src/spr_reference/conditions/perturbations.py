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
:class:`SurfaceTexture`     table / floor / walls textures replaced by seeded procedural ones
                            (checker, stripes, noise in two random colours)
:class:`ObjectLayout`       free objects shifted by up to ``shift`` metres
:class:`Distractor`         ``count`` extra boxes or cylinders (seeded colour, size, yaw) at
                            free spots on the table, in reach and in the policy camera's view;
                            the env rebuilds its model with them (see :class:`Distractor`)
:class:`Paraphrase`         the instruction reworded (seeded choice among rewrites)
:class:`ImageNoise`         Gaussian pixel noise on the policy image
:class:`ImageBlur`          Gaussian blur of the policy image
==========================  ===============================================================

A :class:`PerturbationSet` composes specs with a seed; for a given seed and initial state every
reset yields the same state, image noise included. Model edits (``touches_model``) are undone at
the next reset; a :class:`Distractor` changes the model's structure, so attaching a set with one
rebuilds the env's model once (and attaching one without it rebuilds the base model).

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
from pydantic import BaseModel, ConfigDict, Field, model_validator
from scipy.ndimage import gaussian_filter
from scipy.spatial.transform import Rotation

if TYPE_CHECKING:
    from spr_reference.sim.perturbable import PerturbationTarget

__all__ = [
    "CameraPose",
    "Distractor",
    "ImageBlur",
    "ImageNoise",
    "Lighting",
    "ObjectLayout",
    "Paraphrase",
    "PerturbationSet",
    "PerturbationSpec",
    "RobotInitJoints",
    "SurfaceColor",
    "SurfaceTexture",
]


class _Spec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    touches_model: ClassVar[bool] = False
    moves_arm: ClassVar[bool] = False  # the env then measures the unperturbed start pose first

    def apply(self, env: PerturbationTarget, rng: np.random.Generator) -> None:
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

    def apply(self, env: PerturbationTarget, rng: np.random.Generator) -> None:
        pos, rot = env.camera_pose(env.config.camera)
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
        x, y, z, w = Rotation.from_matrix(new_rot).as_quat()
        env.set_camera_pose(env.config.camera, new_pos, [w, x, y, z])


class RobotInitJoints(_Spec):
    """Offset the arm's initial joints by a random direction of norm ``norm`` radians."""

    kind: Literal["robot_init_joints"] = "robot_init_joints"
    moves_arm: ClassVar[bool] = True
    norm: float = Field(0.1, ge=0, le=1.0)

    def apply(self, env: PerturbationTarget, rng: np.random.Generator) -> None:
        joints = env.arm_joints()
        direction = rng.normal(size=len(joints))
        direction /= max(float(np.linalg.norm(direction)), 1e-12)
        env.set_arm_joints(joints + self.norm * direction, reset_controller=True)


class Lighting(_Spec):
    """Scale every light's diffuse intensity by a factor in ``intensity`` and tilt its direction
    by up to ``max_tilt_deg`` degrees."""

    kind: Literal["lighting"] = "lighting"
    touches_model: ClassVar[bool] = True
    intensity: tuple[float, float] = (0.4, 1.6)
    max_tilt_deg: float = Field(20.0, ge=0, le=90)

    def apply(self, env: PerturbationTarget, rng: np.random.Generator) -> None:
        for i in range(env.num_lights):
            diffuse, direction = env.light(i)
            diffuse = np.clip(diffuse * rng.uniform(*sorted(self.intensity)), 0, 1)
            axis = rng.normal(size=3)
            axis /= max(float(np.linalg.norm(axis)), 1e-12)
            tilt = math.radians(rng.uniform(0, self.max_tilt_deg))
            env.set_light(i, diffuse, Rotation.from_rotvec(axis * tilt).apply(direction))


class SurfaceColor(_Spec):
    """Tint the materials of the table, floor or walls with a random colour (texture kept).

    ``surfaces`` picks geoms by name: ``"table"``, ``"floor"``, ``"wall"``.
    """

    kind: Literal["surface_color"] = "surface_color"
    touches_model: ClassVar[bool] = True
    surfaces: tuple[Literal["table", "floor", "wall"], ...] = ("table", "floor")
    strength: float = Field(0.7, ge=0, le=1)

    def apply(self, env: PerturbationTarget, rng: np.random.Generator) -> None:
        for surface in self.surfaces:
            colour = rng.uniform(0.1, 1.0, size=3)
            env.tint_surface(surface, np.concatenate([(1 - self.strength) + self.strength * colour, [1.0]]))


class SurfaceTexture(_Spec):
    """Replace the textures of the table, floor or walls by seeded procedural ones.

    Each surface draws a pattern among ``patterns`` (checkerboard, stripes at a random angle or
    blotchy noise), two colours and a cell count in ``cells``; the pattern is written into the
    colour texture of every material of the geoms named like the surface and uploaded to the
    renderer. Surfaces whose materials have no texture are left alone (:class:`SurfaceColor`
    tints those). The original textures come back at the next reset.
    """

    kind: Literal["surface_texture"] = "surface_texture"
    touches_model: ClassVar[bool] = True
    surfaces: tuple[Literal["table", "floor", "wall"], ...] = ("table", "floor")
    patterns: tuple[Literal["checker", "stripes", "noise"], ...] = Field(
        ("checker", "stripes", "noise"), min_length=1
    )
    cells: tuple[int, int] = (3, 12)

    def apply(self, env: PerturbationTarget, rng: np.random.Generator) -> None:
        from spr_reference.conditions.textures import procedural_texture

        low, high = sorted(self.cells)
        for surface in self.surfaces:
            pattern = self.patterns[int(rng.integers(len(self.patterns)))]
            colours = rng.uniform(0.05, 1.0, size=(2, 3))
            cells = int(rng.integers(max(low, 1), max(high, 1) + 1))
            for tex in env.surface_textures(surface):
                h, w, _ = env.texture_shape(tex)
                env.write_texture(tex, procedural_texture(pattern, h, w, colours, cells, rng))


class ObjectLayout(_Spec):
    """Shift free objects horizontally by a random offset of at most ``shift`` metres.

    ``objects="distractors"`` moves only the objects no goal mentions; ``"all"`` moves every one.
    """

    kind: Literal["object_layout"] = "object_layout"
    shift: float = Field(0.03, ge=0, le=0.2)
    objects: Literal["all", "distractors"] = "all"

    def apply(self, env: PerturbationTarget, rng: np.random.Generator) -> None:
        named = {g.obj for g in env.goals} | {g.target for g in env.goals if g.target}
        for name in env.movable_objects():
            if self.objects == "distractors" and name in named:
                continue
            radius = self.shift * math.sqrt(rng.uniform())
            angle = rng.uniform(0, 2 * math.pi)
            env.move_object(name, np.array([radius * math.cos(angle), radius * math.sin(angle)]), lift=0.002)


class Distractor(_Spec):
    """Put ``count`` extra objects, not part of the task, at free spots on the table.

    The objects are robosuite primitives (``shape`` ``"box"``: half-extents ``half_size``;
    ``"cylinder"``: radius ``half_size[0]``, half-height ``half_size[2]``) with their own free
    joints, so the env's model is rebuilt with them when a set holding this spec is attached
    (``env.set_perturbations``); the base layout's initial states are mapped onto the larger
    model by joint name. At each reset every distractor gets a seeded colour, a size scale drawn
    in ``scale``, a yaw, and a spot ``clearance`` m from the task objects, fixtures and goal
    regions, within ``spread`` m of the task objects' centre, on the support they rest on, within
    reach and in the policy camera's view (:mod:`spr_reference.conditions.distractor`). It is not one
    of ``env.object_names``: goals, success checks and the expert ignore it.
    """

    kind: Literal["distractor"] = "distractor"
    touches_model: ClassVar[bool] = True
    shape: Literal["box", "cylinder"] = "box"
    half_size: tuple[float, float, float] = (0.022, 0.022, 0.03)
    count: int = Field(1, ge=1, le=4)
    scale: tuple[float, float] = (0.8, 1.25)
    friction: float = Field(1.0, gt=0, le=5)
    density: float = Field(500.0, gt=0, le=20_000)
    clearance: float = Field(0.06, ge=0, le=0.5)
    spread: float = Field(0.3, gt=0, le=1.0)

    @model_validator(mode="after")
    def _positive_sizes(self) -> Distractor:
        if min(self.half_size) <= 0 or max(self.half_size) > 0.15:
            raise ValueError(f"half_size must be in (0, 0.15] m, actual value: {self.half_size}")
        if min(self.scale) <= 0:
            raise ValueError(f"scale must be > 0, actual value: {self.scale}")
        return self

    def model_key(self) -> tuple[object, ...]:
        """What the MJCF depends on: equal keys share one built model."""
        return (self.shape, self.half_size, self.count, self.friction, self.density)

    @property
    def bodies(self) -> tuple[str, ...]:
        """Root bodies of the distractors in a model built with this spec."""
        from spr_reference.conditions.distractor import distractor_names

        return tuple(distractor_names(k)[0] for k in range(self.count))

    def edit_mjcf(self, xml: str) -> str:
        """``xml`` with this spec's distractor bodies (parked off the scene until placed)."""
        from spr_reference.conditions.distractor import add_distractors

        return add_distractors(xml, self)

    def apply(self, env: PerturbationTarget, rng: np.random.Generator) -> None:
        from spr_reference.conditions.distractor import place_distractors

        place_distractors(env, self, rng)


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
    | SurfaceTexture
    | ObjectLayout
    | Distractor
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

    @model_validator(mode="after")
    def _one_distractor(self) -> PerturbationSet:
        kinds = [item.kind for item in self.items]
        if kinds.count("distractor") > 1:
            raise ValueError(
                "a PerturbationSet holds at most one Distractor (use its count for more objects), "
                f"actual number: {kinds.count('distractor')}"
            )
        return self

    @property
    def distractor(self) -> Distractor | None:
        """The set's :class:`Distractor`, if any (it shapes the env's model)."""
        return next((item for item in self.items if isinstance(item, Distractor)), None)

    @property
    def extension(self) -> Distractor | None:
        """What the env's model must hold (a :class:`~spr_reference.sim.perturbable.ModelExtension`):
        the :attr:`distractor`."""
        return self.distractor

    def generators(self, episode_key: int) -> list[np.random.Generator]:
        """One generator per item for the episode keyed ``episode_key`` (the initial state)."""
        return [np.random.default_rng([self.seed, episode_key, k]) for k in range(len(self.items))]

    @property
    def touches_model(self) -> bool:
        """Whether some item edits the MuJoCo model (camera, lights, materials, textures, distractors)."""
        return any(item.touches_model for item in self.items)
