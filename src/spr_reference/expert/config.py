"""Settings of the scripted expert and what it returns at a query.

Example:
    >>> ExpertConfig(chunk_size=1).chunk_size
    1
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from progress_monitor import Plan

__all__ = ["ExpertConfig", "PolicyOutput"]


class ExpertConfig(BaseModel):
    """Settings of the scripted expert (frozen; JSON-serialisable).

    Args:
        chunk_size: actions per answer (the runner executes the chunk, then queries again).
        gain: translation gain, action units per metre of error.
        rot_gain: rotation gain, action units per radian of error.
        tracking: fraction of a commanded delta the OSC controller achieves per step (measured
            ~0.23 on the Panda at 20 Hz); used to roll the chunk forward.
        approach_height: pre-grasp height above the grasp point, metres.
        clearance: extra carrying height above the higher of object and target, metres.
        grasp_steps: steps the gripper closes before lifting.
        release_steps: steps the gripper opens before retreating.
        trajectory_points: points of the planned 2D trajectory in each answer (at most 5 in SPR).
        answer_format: ``"plan"`` (a :class:`Plan`) or ``"text"`` (``format_plan`` output).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    chunk_size: int = Field(8, ge=1, le=64)
    gain: float = Field(15.0, gt=0)
    rot_gain: float = Field(2.0, gt=0)
    tracking: float = Field(0.23, gt=0, le=1)
    approach_height: float = Field(0.10, gt=0)
    clearance: float = Field(0.08, ge=0)
    grasp_steps: int = Field(12, ge=1)
    release_steps: int = Field(10, ge=1)
    trajectory_points: int = Field(5, ge=1, le=32)
    answer_format: str = Field("plan", pattern="^(plan|text)$")


@dataclass(frozen=True, slots=True)
class PolicyOutput:
    """What a policy returns at a query: its answer (text or :class:`Plan`) and an action chunk.

    Attributes:
        answer: the SPR answer (text a parser reads, or a plan).
        actions: the action chunk, shape ``(k, 7)``.
    """

    answer: Plan | str
    actions: NDArray[np.float64]
