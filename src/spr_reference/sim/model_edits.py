"""The bookkeeping of the edits perturbations make to an env's MuJoCo model, and their undoing.

Two kinds: in-place edits of model fields (camera pose, lights, colours, a distractor's size and
mass) and of textures, undone at every reset (:meth:`ModelEdits.restore`); and structural edits
(a :class:`~spr_reference.sim.perturbable.ModelExtension`: distractor bodies with free joints),
which need the model rebuilt from its MJCF (:meth:`ModelEdits.rebuild`) and the base layout's
flattened states mapped onto it by joint name (:meth:`ModelEdits.expand`).
"""

from __future__ import annotations

import gc
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from numpy.typing import NDArray

from spr_reference.sim.build import MODEL_SEED, global_rng_seeded
from spr_reference.sim.camera import free_render_context
from spr_reference.sim.state_map import ModelLayout, StateMap
from spr_reference.sim.textures import TextureStore

if TYPE_CHECKING:
    from spr_reference.sim.perturbable import ModelExtension

__all__ = ["MODEL_FIELDS", "ModelEdits"]

MODEL_FIELDS: Final = (
    "cam_pos",
    "cam_quat",
    "light_diffuse",
    "light_dir",
    "mat_rgba",
    "geom_rgba",
    "geom_size",
    "geom_rbound",
    "geom_aabb",
    "body_mass",
    "body_inertia",
)
"""Model fields perturbations edit in place; restored from the built model at every reset."""


class ModelEdits:
    """Bookkeeping of one env's model edits (see the module docstring)."""

    def __init__(self, sim: Any) -> None:
        self.base_layout: Final = ModelLayout.of(sim.model)
        self.textures: Final = TextureStore()
        self.extension: ModelExtension | None = None  # the extra bodies built into the model
        self.state_map: StateMap | None = None
        self._base_xml: str | None = None
        self._defaults: dict[str, NDArray[Any]] = {}
        self.capture(sim)

    def capture(self, sim: Any) -> None:
        """Record the current model's fields as the values :meth:`restore` goes back to."""
        self._defaults = {name: np.array(getattr(sim.model, name)) for name in MODEL_FIELDS}

    def restore(self, sim: Any) -> None:
        """Undo every in-place edit: model fields and textures."""
        for name, value in self._defaults.items():
            getattr(sim.model, name)[...] = value
        self.textures.restore(sim)

    @property
    def distractor_bodies(self) -> tuple[str, ...]:
        """Root bodies the model extension added (the distractors)."""
        return () if self.extension is None else tuple(self.extension.bodies)

    def needs_rebuild(self, extension: ModelExtension | None) -> bool:
        """Whether the model must be rebuilt to hold ``extension`` (``None``: the base model)."""
        return _model_key(extension) != _model_key(self.extension)

    def rebuild(self, rs_env: Any, extension: ModelExtension | None) -> None:
        """Reload ``rs_env`` from its MJCF with ``extension``'s bodies (``None``: without)."""
        if self._base_xml is None:
            self._base_xml = rs_env.model.get_xml()
        xml = self._base_xml if extension is None else extension.edit_mjcf(self._base_xml)
        free_render_context(rs_env.sim)  # in its own GL context, before the new one is made
        with global_rng_seeded(MODEL_SEED):
            rs_env.reset_from_xml_string(xml)
        gc.collect()  # free the old renderer's GL context now, while EGL is up
        self.textures.forget()  # the new model has the original textures
        self.extension = extension
        self.state_map = None if extension is None else StateMap(self.base_layout, rs_env.sim.model)
        self.capture(rs_env.sim)

    def expand(self, state: NDArray[np.float64], current: NDArray[np.float64]) -> NDArray[np.float64]:
        """A state for the current model: base-layout states get the distractors' joints from
        ``current`` (the model's present state), at rest."""
        if self.state_map is None:
            return state
        return self.state_map.expand(state, keep=current)

    def set_body_poses(self, model: Any, pos: NDArray[np.float64], quat: NDArray[np.float64]) -> None:
        """Write base-model body poses (LIBERO's fixture placements) into the current model."""
        if self.state_map is None:
            model.body_pos[...] = pos
            model.body_quat[...] = quat
        else:
            src, dst = self.state_map.body_src, self.state_map.body_dst
            model.body_pos[dst] = pos[src]
            model.body_quat[dst] = quat[src]


def _model_key(extension: ModelExtension | None) -> tuple[object, ...] | None:
    return None if extension is None else extension.model_key()
