"""The reference torch SPR model: tokenizer, network, training, inference, checkpoints.

Needs ``torch`` and ``safetensors`` (install torch first, CPU build:
``pip install torch==2.13.0 safetensors``). Names load lazily, so ``import spr_reference.model``
costs nothing until one is used::

    from spr_reference.model import SPRPolicy
    policy = SPRPolicy.from_checkpoint("runs/lift/model.safetensors")
    out = policy(observation, "lift the red cube")  # out.text, out.plan, out.actions
"""

from __future__ import annotations

from typing import Any

from spr_reference._lazy import lazy_exports

__all__ = [
    "AnswerSpec",
    "CheckpointError",
    "ModelConfig",
    "ModelError",
    "SPRNet",
    "SPROutput",
    "SPRPolicy",
    "SPRTokenizer",
    "Sample",
    "TokenizerError",
    "TrainConfig",
    "export_checkpoint",
    "load_checkpoint",
    "load_samples",
    "save_checkpoint",
    "synthetic_samples",
    "train",
]

_HOME = {
    "AnswerSpec": "grammar",
    "CheckpointError": "errors",
    "ModelConfig": "config",
    "ModelError": "errors",
    "SPRNet": "network",
    "SPROutput": "policy",
    "SPRPolicy": "policy",
    "SPRTokenizer": "tokenizer",
    "Sample": "data",
    "TokenizerError": "errors",
    "TrainConfig": "config",
    "export_checkpoint": "checkpoint",
    "load_checkpoint": "checkpoint",
    "load_samples": "records",
    "save_checkpoint": "checkpoint",
    "synthetic_samples": "data",
    "train": "train",
}


_, _resolve, __dir__ = lazy_exports(__name__, _HOME, globals())


def __getattr__(name: str) -> Any:
    if _HOME.get(name, "errors") != "errors":
        try:
            import safetensors  # noqa: F401
            import torch  # noqa: F401
        except ImportError:
            raise ImportError(
                "spr_reference.model needs torch and safetensors: "
                "pip install torch==2.13.0 safetensors (CPU build; install torch first)"
            ) from None
    return _resolve(name)
