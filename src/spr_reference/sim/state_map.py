"""Mapping flattened MuJoCo states between two models of one scene, by joint and body name.

A scene edit (a distractor object added to the MJCF) gives a larger model: new bodies, new
free joints, so the flattened states of the base layout (LIBERO's fixed 50 per task, ours for
lift/stack) no longer fit its ``qpos``/``qvel``. :class:`StateMap` copies every base joint's
``qpos``/``qvel`` to the joint of the same name in the edited model and leaves the new joints at
their reference pose (``qpos0``) at rest, for the caller to place.

Example:
    >>> base = ModelLayout.of(model)  # doctest: +SKIP
    >>> full = StateMap(base, edited_model).expand(state)  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

__all__ = ["ModelLayout", "StateMap"]

# qpos and qvel widths of mjJNT_FREE, mjJNT_BALL, mjJNT_SLIDE, mjJNT_HINGE.
_QPOS_WIDTH: Final = (7, 4, 1, 1)
_QVEL_WIDTH: Final = (6, 3, 1, 1)


def _raw(model: Any) -> Any:
    return getattr(model, "_model", model)  # robosuite's MjModel wrapper or a mujoco.MjModel


@dataclass(frozen=True)
class ModelLayout:
    """Where each named joint lives in ``qpos``/``qvel``, and the body names, of one model."""

    nq: int
    nv: int
    joints: dict[str, tuple[int, int, int]]  # name -> (qpos address, dof address, joint type)
    bodies: tuple[str, ...]

    @property
    def state_dim(self) -> int:
        """Length of a flattened state ``[time, qpos, qvel]``."""
        return 1 + self.nq + self.nv

    @classmethod
    def of(cls, model: Any) -> ModelLayout:
        """The layout of a (robosuite-wrapped or raw) MuJoCo model."""
        import mujoco

        m = _raw(model)
        joints = {}
        for j in range(m.njnt):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            if name:
                joints[name] = (int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j]), int(m.jnt_type[j]))
        bodies = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or "" for b in range(m.nbody))
        return cls(int(m.nq), int(m.nv), joints, bodies)


class StateMap:
    """Expand flattened states of a ``base`` layout onto a larger ``model`` of the same scene.

    Raises:
        ValueError: a base joint is missing from ``model`` or has another type there.
    """

    def __init__(self, base: ModelLayout, model: Any) -> None:
        m = _raw(model)
        self.base: Final = base
        self.target: Final = ModelLayout.of(m)
        self._qpos0 = np.array(m.qpos0, dtype=np.float64)
        qpos_src: list[int] = []
        qpos_dst: list[int] = []
        qvel_src: list[int] = []
        qvel_dst: list[int] = []
        for name, (qadr, dadr, jtype) in base.joints.items():
            if name not in self.target.joints:
                raise ValueError(f"joint {name!r} of the base model is missing from the edited model")
            tq, td, ttype = self.target.joints[name]
            if ttype != jtype:
                raise ValueError(f"joint {name!r} changed type from {jtype} to {ttype} in the edited model")
            qpos_src.extend(range(qadr, qadr + _QPOS_WIDTH[jtype]))
            qpos_dst.extend(range(tq, tq + _QPOS_WIDTH[jtype]))
            qvel_src.extend(range(dadr, dadr + _QVEL_WIDTH[jtype]))
            qvel_dst.extend(range(td, td + _QVEL_WIDTH[jtype]))
        self._qpos = (np.array(qpos_src, dtype=np.int64), np.array(qpos_dst, dtype=np.int64))
        self._qvel = (np.array(qvel_src, dtype=np.int64), np.array(qvel_dst, dtype=np.int64))
        index = {name: i for i, name in enumerate(self.target.bodies)}
        pairs = [(i, index[name]) for i, name in enumerate(base.bodies) if name in index]
        self.body_src: Final = np.array([p[0] for p in pairs], dtype=np.int64)
        self.body_dst: Final = np.array([p[1] for p in pairs], dtype=np.int64)

    def expand(
        self, state: NDArray[np.float64], keep: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """The edited model's flattened state for a base state: the new joints take their
        ``qpos`` from ``keep`` (an edited-model state; default: ``qpos0``), at rest.

        A state already of the edited model's size is returned unchanged.

        Raises:
            ValueError: ``state`` fits neither model.
        """
        flat = np.asarray(state, dtype=np.float64).reshape(-1)
        if flat.size == self.target.state_dim:
            return flat
        if flat.size != self.base.state_dim:
            raise ValueError(
                f"a state must have {self.base.state_dim} (base model) or {self.target.state_dim} "
                f"(edited model) values, actual size: {flat.size}"
            )
        nq = self.base.nq
        qpos = (
            self._qpos0.copy() if keep is None else np.array(keep[1 : 1 + self.target.nq], dtype=np.float64)
        )
        qpos[self._qpos[1]] = flat[1 : 1 + nq][self._qpos[0]]
        qvel = np.zeros(self.target.nv)
        qvel[self._qvel[1]] = flat[1 + nq :][self._qvel[0]]
        return np.concatenate([flat[:1], qpos, qvel])
