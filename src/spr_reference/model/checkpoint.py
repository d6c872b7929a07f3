"""Checkpoints: one safetensors file of weights, with the config, vocabulary and stats as JSON metadata.

No pickle anywhere: weights are read with ``safetensors`` and everything else is JSON, so loading
a checkpoint never runs code. Writes are atomic (a temporary file in the same folder, flushed,
then renamed), so a crash never leaves a half-written checkpoint under the final name. The
optimiser state for resuming lives beside it in ``<name>.optim.safetensors``.

Weights are stored as float32, or as float16 with ``half=True`` (:func:`export_checkpoint`: half
the size, for shipping); loading always gives a float32 network.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import torch
from pydantic import ValidationError
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from spr_reference.model.config import ModelConfig
from spr_reference.model.data import ActionStats
from spr_reference.model.errors import CheckpointError, ModelError
from spr_reference.model.network import SPRNet
from spr_reference.model.tokenizer import SPRTokenizer

__all__ = [
    "FORMAT",
    "Checkpoint",
    "export_checkpoint",
    "load_checkpoint",
    "load_optimizer",
    "save_checkpoint",
]

FORMAT: Final = "spr-reference-model"
VERSION: Final = "1"


@dataclass
class Checkpoint:
    """A loaded checkpoint: the network (in eval mode) and what it needs to read and write answers."""

    net: SPRNet
    tokenizer: SPRTokenizer
    stats: ActionStats
    config: ModelConfig
    info: dict[str, Any]


def _atomic_save(tensors: dict[str, torch.Tensor], path: Path, metadata: dict[str, str]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, tmp, metadata=metadata)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes the file private; a checkpoint is meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_checkpoint(
    path: str | Path,
    net: SPRNet,
    tokenizer: SPRTokenizer,
    stats: ActionStats,
    *,
    info: dict[str, Any] | None = None,
    optimizer: torch.optim.Optimizer | None = None,
    half: bool = False,
) -> Path:
    """Write ``net`` (and optionally the optimiser state) atomically; returns the path.

    Args:
        path: the ``.safetensors`` file to write.
        net: the network; its config is stored with it.
        tokenizer: the tokenizer (its learned words are stored).
        stats: the action statistics used to bin the training actions.
        info: JSON-ready extras (step, metrics, variant).
        optimizer: also write ``<path stem>.optim.safetensors`` for resuming.
        half: store floating-point weights as float16 (loading casts them back to float32).
    """
    path = Path(path)
    metadata = {
        "format": FORMAT,
        "version": VERSION,
        "config": net.config.model_dump_json(),
        "tokenizer": tokenizer.to_json(),
        "action_stats": json.dumps(stats.to_dict()),
        "info": json.dumps(info or {}),
    }
    weights = dict(net.state_dict())
    if half:
        weights = {k: v.half() if v.is_floating_point() else v for k, v in weights.items()}
    _atomic_save(weights, path, metadata)
    if optimizer is not None:
        tensors: dict[str, torch.Tensor] = {}
        state = optimizer.state_dict()
        for index, values in state["state"].items():
            for key, value in values.items():
                tensors[f"{index}.{key}"] = torch.as_tensor(value)
        groups = json.dumps(state["param_groups"])
        _atomic_save(tensors, optimizer_path(path), {"format": FORMAT + "-optim", "param_groups": groups})
    return path


def export_checkpoint(source: str | Path, target: str | Path, *, half: bool = True) -> Path:
    """Copy checkpoint ``source`` to ``target`` without its optimiser state (float16 by default).

    Example: ``export_checkpoint("runs/lift/model.safetensors", "lift.safetensors")`` is how the
    shipped checkpoints were made from training runs.
    """
    ckpt = load_checkpoint(source)
    return save_checkpoint(target, ckpt.net, ckpt.tokenizer, ckpt.stats, info=ckpt.info, half=half)


def optimizer_path(path: str | Path) -> Path:
    """Where the optimiser state of checkpoint ``path`` lives."""
    path = Path(path)
    return path.with_name(path.name.removesuffix(".safetensors") + ".optim.safetensors")


def _read(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    if not path.is_file():
        raise CheckpointError(path, "no such file")
    try:
        with safe_open(str(path), framework="pt") as f:
            metadata = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 (safe_open has no __iter__)
    except (SafetensorError, OSError, ValueError, RuntimeError) as err:
        raise CheckpointError(
            path, f"not a readable safetensors file (truncated or corrupt?): {err}"
        ) from None
    return tensors, metadata


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Load a checkpoint written by :func:`save_checkpoint`.

    Raises:
        CheckpointError: the file is missing, truncated, corrupt, of another format or does not
            match its own config; the message names the file.
    """
    path = Path(path)
    tensors, metadata = _read(path)
    if metadata.get("format") != FORMAT:
        raise CheckpointError(path, f"not an {FORMAT} checkpoint (format: {metadata.get('format')!r})")
    if metadata.get("version") != VERSION:
        raise CheckpointError(
            path, f"unsupported version {metadata.get('version')!r} (this code reads {VERSION})"
        )
    try:
        config = ModelConfig.model_validate_json(metadata["config"])
        tokenizer = SPRTokenizer.from_dict(json.loads(metadata["tokenizer"]))
        stats = ActionStats.from_dict(json.loads(metadata["action_stats"]))
        info = json.loads(metadata.get("info", "{}"))
    except (KeyError, ValueError, TypeError, ValidationError, ModelError) as err:
        raise CheckpointError(path, f"bad metadata: {err}") from None
    net = SPRNet(config, tokenizer.vocab_size)
    try:
        net.load_state_dict(
            {k: v.float() if v.is_floating_point() else v for k, v in tensors.items()}, strict=True
        )
    except RuntimeError as err:
        raise CheckpointError(path, f"the weights do not match the stored config: {err}") from None
    net.eval()
    return Checkpoint(net, tokenizer, stats, config, info)


def load_optimizer(path: str | Path, optimizer: torch.optim.Optimizer) -> None:
    """Restore the optimiser state written beside checkpoint ``path``."""
    opt_path = optimizer_path(path)
    tensors, metadata = _read(opt_path)
    if metadata.get("format") != FORMAT + "-optim":
        raise CheckpointError(opt_path, "not an optimiser state file")
    state: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in tensors.items():
        index, key = name.split(".", 1)
        state.setdefault(int(index), {})[key] = value
    try:
        optimizer.load_state_dict({"state": state, "param_groups": json.loads(metadata["param_groups"])})
    except (KeyError, ValueError, RuntimeError) as err:
        raise CheckpointError(opt_path, f"the optimiser state does not match the model: {err}") from None
