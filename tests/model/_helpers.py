"""Helpers of the model tests."""

from __future__ import annotations

from progress_monitor import Plan
from spr_reference.model.config import ModelConfig, TrainConfig
from spr_reference.model.grammar import AnswerSpec

TINY = ModelConfig(image_size=32, channels=(8, 16), grid=4, d_model=32, layers=1, heads=2,
                   answer=AnswerSpec(chunk=2))  # fmt: skip


def tiny_train_config(**update: object) -> TrainConfig:
    """A config that trains in about a second."""
    base = {"model": TINY, "steps": 4, "batch_size": 8, "val_every": 2, "checkpoint_every": 2,
            "val_fraction": 0.1, "progress": False, "lr": 3e-3, "warmup_steps": 0, "threads": 1}  # fmt: skip
    return TrainConfig(**{**base, **update})


def bare(plan: Plan) -> Plan:
    """The plan without its actions."""
    return Plan(count=plan.count, subtasks=plan.subtasks, trajectory=plan.trajectory, depth=plan.depth)
