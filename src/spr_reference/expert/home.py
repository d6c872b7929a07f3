"""A recovery that changes how the arm goes back: the rewind driven home by a pose controller.

SPR's rewind asks the policy itself to "return to initial position", and a policy only goes back
as well as it learned to. The LIBERO-Object model returns the gripper's position but not its turn
(docs/results.md, ``robot-init``: 2-7 degrees off through both rewinds of a failed episode), so
from "home" it misses the same way again. :class:`HomeRewind` wraps any policy: the policy still
answers every query (the monitor reads its plans as before), but under the rewind instruction its
action chunk is replaced by a chunk of the same length from a pose controller
(:func:`~spr_reference.expert.scripted.track_pose`, the scripted expert's) that drives the grip
site to the env's :attr:`~spr_reference.sim.env.SimEnv.home_pose` (position and rotation, rising
first when low), gripper open. The home pose is the arm's own start, read at the reset before the
episode's perturbations: a robot's home configuration, not anything about the objects.

Outside the rewind the wrapper changes nothing: an episode without a rewind is the same step for
step.

Example:
    >>> from spr_reference.model import SPRPolicy  # doctest: +SKIP
    >>> policy = HomeRewind(SPRPolicy.pretrained("libero_object/1"), env)  # doctest: +SKIP
    >>> # or, in the evaluation: spr eval --policies spr+cal_app+home ...
    >>> run_episode(env, policy, monitor)  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from progress_monitor import REWIND_INSTRUCTION
from spr_reference.expert.config import ExpertConfig
from spr_reference.expert.scripted import rewind_target, track_pose
from spr_reference.sim.geometry import rotation_error

__all__ = ["HomeRewind", "home_actions"]


def home_actions(
    eef_pos: NDArray[np.float64],
    eef_quat: NDArray[np.float64],
    home: tuple[NDArray[np.float64], NDArray[np.float64]],
    steps: int,
    config: ExpertConfig | None = None,
) -> NDArray[np.float64]:
    """``steps`` actions from the grip site at ``eef_pos`` / ``eef_quat`` (x-y-z-w) towards
    ``home`` (position, rotation matrix), gripper open; shape ``(steps, 7)``.

    Example:
        >>> home = (np.array([0.0, 0.0, 1.0]), np.eye(3))
        >>> a = home_actions(np.array([0.0, 0.0, 0.9]), np.array([0.0, 0.0, 0.0, 1.0]), home, 8)
        >>> a.shape, bool(a[0, 2] > 0), float(a[0, 6])
        ((8, 7), True, -1.0)
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, actual value: {steps}")
    pos = np.asarray(eef_pos, dtype=np.float64)
    current = Rotation.from_quat(np.asarray(eef_quat, dtype=np.float64)).as_matrix()
    target = rewind_target(pos, np.asarray(home[0], dtype=np.float64))
    turn = rotation_error(np.asarray(home[1], dtype=np.float64), current)
    return track_pose(pos, target, turn, -1.0, config or ExpertConfig(), steps)


class HomeRewind:
    """A policy whose rewind chunks drive the arm to the env's home pose (module docstring).

    Args:
        policy: the policy to wrap (any ``policy(observation, instruction)`` returning a dataclass
            with ``actions``, e.g. :class:`~spr_reference.model.SPROutput`, or an ``(answer, actions)``
            pair); shared, not copied.
        env: the env the episode runs in (its ``home_pose`` is read at every rewind query).
        rewind_instruction: the instruction the monitor rewinds with (the monitor config's
            ``rewind.instruction``).
        config: the controller's gains (default: the scripted expert's).
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        *,
        rewind_instruction: str = REWIND_INSTRUCTION,
        config: ExpertConfig | None = None,
    ) -> None:
        self.policy: Final = policy
        self.env: Final = env
        self.rewind_instruction: Final = rewind_instruction
        self.config: Final = config or ExpertConfig()

    def reset(self) -> None:
        """A new episode (passed through to the policy)."""
        if hasattr(self.policy, "reset"):
            self.policy.reset()

    def __call__(self, observation: Any, instruction: str) -> Any:
        """The policy's answer; under the rewind instruction, with the controller's chunk."""
        out = self.policy(observation, instruction)
        if instruction != self.rewind_instruction:
            return out
        chunk = out[1] if isinstance(out, tuple) else out.actions
        steps = max(len(chunk), 1)
        home = self.env.home_pose
        actions = home_actions(observation.eef_pos, observation.eef_quat, home, steps, self.config)
        return (out[0], actions) if isinstance(out, tuple) else replace(out, actions=actions)

    def __repr__(self) -> str:
        return f"HomeRewind({self.policy!r})"
