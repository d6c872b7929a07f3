"""Checkpoints: one safetensors file of weights, with the config, vocabulary and stats as JSON metadata.

No pickle anywhere: weights are read with ``safetensors`` and everything else is JSON, so loading
a checkpoint never runs code. Writes are atomic (a temporary file in the same folder, flushed,
then renamed), so a crash never leaves a half-written checkpoint under the final name. The
optimiser state for resuming lives beside it in ``<name>.optim.safetensors``.

Loading checks before it trusts: the tensor names and shapes the file declares must be the ones
its config builds (compared on the ``meta`` device, so a crafted ``d_model`` allocates nothing),
the weights must match the ``sha256`` stored in the metadata (:func:`weights_sha256`; files
written before it existed have none and are not checked), and every weight must be finite.

Weights are stored as float32, or as float16 with ``half=True`` (:func:`export_checkpoint`: half
the size, for shipping); loading always gives a float32 network.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import torch
from pydantic import ValidationError
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from progress_monitor.atomic import atomic_path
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
    "weights_sha256",
]

FORMAT: Final = "spr-reference-model"
VERSION: Final = "1"
_HASH: Final = "sha256"


@dataclass
class Checkpoint:
    """A loaded checkpoint: the network (in eval mode) and what it needs to read and write answers."""

    net: SPRNet
    tokenizer: SPRTokenizer
    stats: ActionStats
    config: ModelConfig
    info: dict[str, Any]


def weights_sha256(tensors: Mapping[str, torch.Tensor]) -> str:
    """The sha256 of tensors as stored: each name, dtype, shape and raw bytes, in name order."""
    digest = hashlib.sha256()
    for name in sorted(tensors):
        tensor = tensors[name].detach().contiguous().cpu()
        digest.update(f"{name}\0{tensor.dtype}\0{tuple(tensor.shape)}\0".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy())
    return digest.hexdigest()


def _atomic_save(tensors: dict[str, torch.Tensor], path: Path, metadata: dict[str, str]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    stored = {k: v.detach().contiguous().cpu() for k, v in tensors.items()}
    with atomic_path(path) as tmp:
        save_file(stored, str(tmp), metadata={**metadata, _HASH: weights_sha256(stored)})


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


_READ_ERRORS: Final = (SafetensorError, OSError, ValueError, RuntimeError, TypeError, OverflowError)


def _header(path: Path) -> tuple[dict[str, str], dict[str, tuple[int, ...]]]:
    """The metadata and each tensor's shape, read from the header alone (no tensor is loaded)."""
    if not path.is_file():
        raise CheckpointError(path, "no such file")
    try:
        with safe_open(str(path), framework="pt") as f:
            metadata = dict(f.metadata() or {})
            shapes = {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}  # noqa: SIM118
    except _READ_ERRORS as err:
        raise CheckpointError(
            path, f"not a readable safetensors file (truncated or corrupt?): {err}"
        ) from None
    return metadata, shapes


def _tensors(path: Path, metadata: Mapping[str, str]) -> dict[str, torch.Tensor]:
    """Every tensor of the file, checked against the stored hash (if any) and for finiteness."""
    try:
        with safe_open(str(path), framework="pt") as f:
            tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 (safe_open has no __iter__)
    except _READ_ERRORS as err:
        raise CheckpointError(
            path, f"not a readable safetensors file (truncated or corrupt?): {err}"
        ) from None
    stored = metadata.get(_HASH)
    if stored is not None and weights_sha256(tensors) != stored:
        raise CheckpointError(path, f"the weights do not match their sha256 {stored[:16]}... (corrupted?)")
    for name, tensor in tensors.items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise CheckpointError(path, f"tensor {name!r} holds NaN or infinite values")
    return tensors


def _read(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    metadata, _ = _header(path)
    return _tensors(path, metadata), metadata


def _check_shapes(
    path: Path, config: ModelConfig, vocab_size: int, shapes: Mapping[str, tuple[int, ...]]
) -> None:
    """The file's tensors must be exactly the ones ``config`` builds (checked on the meta device)."""
    try:
        with torch.device("meta"):  # shapes only: a crafted config allocates nothing
            expected = {k: tuple(v.shape) for k, v in SPRNet(config, vocab_size).state_dict().items()}
    except (ValueError, RuntimeError, TypeError) as err:
        raise CheckpointError(path, f"bad metadata: the config cannot build a network: {err}") from None
    missing = sorted(set(expected) - set(shapes))
    unexpected = sorted(set(shapes) - set(expected))
    if missing or unexpected:
        raise CheckpointError(
            path,
            f"the weights do not match the stored config: missing {missing[:3]}, unexpected {unexpected[:3]}",
        )
    for name, shape in expected.items():
        if shapes[name] != shape:
            raise CheckpointError(
                path,
                f"the weights do not match the stored config: {name!r} has shape {list(shapes[name])} "
                f"in the file, the config needs {list(shape)}",
            )


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Load a checkpoint written by :func:`save_checkpoint`.

    Raises:
        CheckpointError: the file is missing, truncated, corrupt, of another format or does not
            match its own config; the message names the file.
    """
    path = Path(path)
    metadata, shapes = _header(path)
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
    except (KeyError, ValueError, TypeError, RecursionError, ValidationError, ModelError) as err:
        raise CheckpointError(path, f"bad metadata: {err}") from None
    if not isinstance(info, dict):
        raise CheckpointError(
            path, f"bad metadata: info must be a JSON object, actual type: {type(info).__name__}"
        )
    _check_shapes(path, config, tokenizer.vocab_size, shapes)
    tensors = _tensors(path, metadata)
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
    try:
        for name, value in tensors.items():
            index, key = name.split(".", 1)
            state.setdefault(int(index), {})[key] = value
        optimizer.load_state_dict({"state": state, "param_groups": json.loads(metadata["param_groups"])})
    except (KeyError, ValueError, TypeError, RuntimeError, RecursionError) as err:
        raise CheckpointError(opt_path, f"the optimiser state does not match the model: {err}") from None
