"""Configuration of the network and of training (pydantic; defaults that train on two CPU cores)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from spr_reference.model.errors import ModelError
from spr_reference.model.grammar import AnswerSpec

__all__ = ["VARIANTS", "AugmentConfig", "ModelConfig", "TrainConfig", "load_train_config"]

Variant = Literal["full", "no_rewind", "no_semantics", "baseline"]
VARIANTS: tuple[str, ...] = ("full", "no_rewind", "no_semantics", "baseline")


class ModelConfig(BaseModel):
    """The network: a small CNN per camera, instruction tokens, a causal transformer decoder.

    Example:
        >>> ModelConfig(d_model=64, layers=2).heads
        4
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    image_size: int = Field(128, ge=32, le=256, description="images are resized to this square side")
    wrist: bool = Field(False, description="also encode the wrist camera")
    channels: tuple[int, ...] = (32, 64, 96, 128)
    grid: int = Field(8, ge=2, le=16, description="image tokens per side")
    wrist_grid: int = Field(4, ge=1, le=16)
    shared_encoder: bool = Field(
        False,
        description="the wrist camera goes through the policy camera's CNN body (its own token "
        "projection and positions): about 0.4M parameters fewer than a CNN of its own",
    )
    gripper_width: bool = Field(
        False,
        description="also read the gripper's opening (the distance between the fingers, metres) as "
        "one prefix token: proprioception, the one state the images show least while a grasp closes",
    )
    render_samples: int | None = Field(
        None,
        ge=0,
        le=16,
        description="multisamples of the frames the model is trained on (None: the scene's own, 4); "
        "`spr eval` renders this model's episodes the same way",
    )
    d_model: int = Field(128, ge=16)
    layers: int = Field(4, ge=1, le=12)
    heads: int = Field(4, ge=1)
    mlp_ratio: int = Field(4, ge=1, le=8)
    dropout: float = Field(0.0, ge=0.0, lt=1.0)
    max_instruction_tokens: int = Field(16, ge=1, le=64)
    max_answer_tokens: int = Field(256, ge=8, le=1024)
    answer: AnswerSpec = AnswerSpec()

    @model_validator(mode="after")
    def _check(self) -> ModelConfig:
        if self.shared_encoder and not self.wrist:
            raise ValueError("shared_encoder needs wrist: true (it shares the CNN with the wrist camera)")
        if self.d_model % self.heads:
            raise ValueError(f"d_model ({self.d_model}) must be divisible by heads ({self.heads})")
        if self.max_answer_tokens < self.answer.max_length():
            raise ValueError(
                f"max_answer_tokens ({self.max_answer_tokens}) must be >= the longest answer of the spec "
                f"({self.answer.max_length()})"
            )
        return self


class AugmentConfig(BaseModel):
    """Training-time image augmentation (:mod:`spr_reference.model.augment`).

    Example:
        >>> AugmentConfig(shift=4).brightness
        0.0
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    shift: int = Field(0, ge=0, le=32, description="random shift in pixels at the model's image size")
    brightness: float = Field(0.0, ge=0.0, lt=1.0, description="factor drawn in [1 - a, 1 + a]")
    contrast: float = Field(0.0, ge=0.0, lt=1.0, description="factor drawn in [1 - a, 1 + a]")
    saturation: float = Field(0.0, ge=0.0, lt=1.0, description="factor drawn in [1 - a, 1 + a]")


class TrainConfig(BaseModel):
    """Training: variant, optimisation, validation and checkpoint cadence.

    ``variant`` sets the answer fields (``baseline``: trajectory and actions only;
    ``no_semantics``: points-only subtasks; ``no_rewind``: drops rewind samples; ``full``).

    Example:
        >>> TrainConfig(variant="baseline").model_for_variant().answer.fields()
        ('traj', 'actions')
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    variant: Variant = "full"
    """``no-semantics``/``no-rewind`` (the curation's spelling) are accepted too."""
    model: ModelConfig = ModelConfig()
    steps: int = Field(3000, ge=1)
    batch_size: int = Field(64, ge=1)
    lr: float = Field(1e-3, gt=0.0)
    weight_decay: float = Field(0.01, ge=0.0)
    warmup_steps: int = Field(100, ge=0)
    grad_clip: float = Field(1.0, gt=0.0)
    seed: int = 0
    val_fraction: float = Field(0.05, ge=0.0, lt=1.0)
    val_every: int = Field(250, ge=1)
    val_batches: int = Field(4, ge=1)
    checkpoint_every: int = Field(250, ge=1)
    keep_checkpoints: int = Field(2, ge=1)
    threads: int = Field(2, ge=1, le=64)
    min_word_count: int = Field(1, ge=1)
    max_samples: int | None = Field(None, ge=1, description="use at most this many samples")
    progress: bool = True
    augment: AugmentConfig | None = Field(None, description="image augmentation (none by default)")

    @field_validator("variant", mode="before")
    @classmethod
    def _underscore(cls, value: object) -> object:
        return value.replace("-", "_") if isinstance(value, str) else value

    def model_for_variant(self) -> ModelConfig:
        """The model config with the answer fields this variant writes."""
        answer = self.model.answer
        if self.variant == "baseline":
            answer = answer.model_copy(update={"count": False, "subtasks": "none"})
        elif self.variant == "no_semantics":
            answer = answer.model_copy(update={"subtasks": "positions"})
        elif answer.subtasks == "none":
            answer = answer.model_copy(update={"subtasks": "goals"})
        return self.model.model_copy(update={"answer": answer})


def load_train_config(path: str | Path | None) -> TrainConfig:
    """A training config from a JSON file (``None``: the defaults); errors name the file.

    A config may start from another one: ``"base": "libero_object_fast.json"`` (a path relative to
    the config's own folder) takes every value of that file, then this file's values over it (nested
    objects such as ``model`` and ``augment`` merged key by key).

    Example:
        >>> load_train_config(CONFIGS / "stack.json").model.max_instruction_tokens
        8
    """
    if path is None:
        return TrainConfig()
    try:
        return TrainConfig.model_validate(_resolved(Path(path), ()))
    except (OSError, json.JSONDecodeError, ValidationError) as err:
        raise ModelError(f"bad training config {str(path)!r}: {err}") from None


CONFIGS = Path(__file__).resolve().parent / "configs"
"""The shipped models' training configs."""


def _resolved(path: Path, chain: tuple[Path, ...]) -> dict[str, object]:
    """The JSON object of ``path`` over the one its ``base`` names, recursively."""
    if path.resolve() in chain:
        cycle = " -> ".join(str(p) for p in (*chain, path.resolve()))
        raise ModelError(f"bad training config {str(chain[0])!r}: its bases form a cycle: {cycle}")
    values = json.loads(path.read_text())
    if not isinstance(values, dict):
        raise ModelError(
            f"bad training config {str(path)!r}: a JSON object is needed, not {type(values).__name__}"
        )
    base = values.pop("base", None)
    if base is None:
        return values
    if not isinstance(base, str):
        raise ModelError(f"bad training config {str(path)!r}: 'base' must be a file name, not {base!r}")
    base_path = path.parent / base
    if not base_path.is_file():
        raise ModelError(f"bad training config {str(path)!r}: its base {str(base_path)!r} does not exist")
    return _merged(_resolved(base_path, (*chain, path.resolve())), values)


def _merged(base: dict[str, object], over: dict[str, object]) -> dict[str, object]:
    """``over``'s values over ``base``'s, nested objects key by key."""
    out = dict(base)
    for key, value in over.items():
        below = out.get(key)
        out[key] = _merged(below, value) if isinstance(below, dict) and isinstance(value, dict) else value
    return out
