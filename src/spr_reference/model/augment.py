"""Image augmentation for training: random shifts with the image-space labels moved along, and
colour jitter.

A *shift* pads each image by ``shift`` pixels (edge replicated) and crops it back at a random
offset, as image-based robot policies routinely do (DrQ, Diffusion Policy). Unlike those, our
targets contain image points (subtask goals, the trajectory), so every coordinate token of the
answer moves with the image content: a content shift of ``d`` pixels at side ``S`` moves the
points by ``d * 256 / S`` on the 256 grid (clipped to it). Counts, words and actions do not change.

*Colour jitter* scales brightness, contrast and saturation by independent factors drawn
uniformly in ``[1 - a, 1 + a]``. The wrist image, when present, is shifted and jittered with its
own draws (it carries no point labels).

Every draw comes from the ``torch.Generator`` passed in; :func:`step_generator` makes it a
function of ``(seed, step)``, so a resumed run sees exactly the batches an uninterrupted one would.

Example:
    >>> import torch
    >>> from spr_reference.model.config import AugmentConfig
    >>> batch = {"images": torch.zeros(2, 32, 32, 3, dtype=torch.uint8), "wrist": None}
    >>> out = augment_batch(batch, AugmentConfig(shift=2), step_generator(0, 0))
    >>> out["images"].shape
    torch.Size([2, 32, 32, 3])
"""

from __future__ import annotations

from typing import Any, Final

import torch
import torch.nn.functional as F

from spr_reference.model.config import AugmentConfig
from spr_reference.model.grammar import AFTER_POS, AFTER_TRAJ, GX, GY, PX, PY, TX, TY
from spr_reference.model.vocab import NUM_BASE

__all__ = ["augment_batch", "step_generator"]

_X_KINDS: Final = (GX, PX, TX)
_Y_KINDS: Final = (GY, PY, TY)
_AFTER_POINT: Final = (AFTER_POS, AFTER_TRAJ)  # next token: another point's x, or <end>
_GRID: Final = 256


def step_generator(seed: int, step: int) -> torch.Generator:
    """The augmentation generator of training step ``step`` (independent of the batch order's)."""
    return torch.Generator().manual_seed(seed * 1_000_003 + step + 500_009)


def augment_batch(batch: dict[str, Any], config: AugmentConfig, generator: torch.Generator) -> dict[str, Any]:
    """A copy of a training batch with augmented images and the point tokens moved with them.

    Args:
        batch: a batch from :meth:`~spr_reference.model.train.EncodedSet.batch` (``images``,
            ``wrist``, and, for the label shift, ``inputs``, ``targets``, ``slots``).
        config: what to apply.
        generator: the only source of randomness.
    """
    out = dict(batch)
    images = batch["images"]
    if config.shift:
        images, dx, dy = _shift(images, config.shift, generator)
        if "inputs" in batch:
            side = images.shape[1]
            grid_dx = torch.round(dx.float() * _GRID / side).long()
            grid_dy = torch.round(dy.float() * _GRID / side).long()
            out["inputs"], out["targets"] = _move_points(batch, grid_dx, grid_dy)
    out["images"] = _jitter(images, config, generator)
    wrist = batch.get("wrist")
    if wrist is not None:
        if config.shift:
            wrist, _, _ = _shift(wrist, config.shift, generator)
        out["wrist"] = _jitter(wrist, config, generator)
    return out


def _shift(
    images: torch.Tensor, pad: int, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pad by ``pad`` (edge replicated), crop back at a random offset; returns the images and the
    content shift ``(dx, dy)`` in pixels per image (positive: content moved right/down)."""
    b, h, w, _ = images.shape
    x = F.pad(images.permute(0, 3, 1, 2).float(), (pad, pad, pad, pad), mode="replicate")
    ox = torch.randint(0, 2 * pad + 1, (b,), generator=generator)
    oy = torch.randint(0, 2 * pad + 1, (b,), generator=generator)
    rows = oy[:, None] + torch.arange(h)[None, :]  # (B, H)
    cols = ox[:, None] + torch.arange(w)[None, :]  # (B, W)
    idx = torch.arange(b)[:, None, None]
    cropped = x.permute(0, 2, 3, 1)[idx, rows[:, :, None], cols[:, None, :]]  # (B, H, W, 3)
    return cropped.to(torch.uint8).contiguous(), pad - ox, pad - oy


def _move_points(
    batch: dict[str, Any], dx: torch.Tensor, dy: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Shift every coordinate token of the answer (inputs and targets alike) by ``(dx, dy)``."""
    inputs, targets, slots = batch["inputs"], batch["targets"], batch["slots"]
    # The full answer is inputs[:, 0] followed by targets; slots[:, t] is the kind of targets[:, t].
    answer = torch.cat([inputs[:, :1], targets], dim=1)
    kinds = slots // 16
    target_is_num = (targets >= NUM_BASE) & (targets < NUM_BASE + _GRID)
    is_x = torch.isin(kinds, torch.tensor(_X_KINDS)) | (
        torch.isin(kinds, torch.tensor(_AFTER_POINT)) & target_is_num
    )
    is_y = torch.isin(kinds, torch.tensor(_Y_KINDS))
    moved = targets.clone()
    for mask, delta in ((is_x, dx), (is_y, dy)):
        shifted = (targets - NUM_BASE + delta[:, None]).clamp(0, _GRID - 1) + NUM_BASE
        moved = torch.where(mask, shifted, moved)
    answer = torch.cat([answer[:, :1], moved], dim=1)
    return answer[:, :-1].contiguous(), answer[:, 1:].contiguous()


def _jitter(images: torch.Tensor, config: AugmentConfig, generator: torch.Generator) -> torch.Tensor:
    if not (config.brightness or config.contrast or config.saturation):
        return images
    b = images.shape[0]

    def factor(amount: float) -> torch.Tensor:
        return 1.0 + (torch.rand(b, 1, 1, 1, generator=generator) * 2.0 - 1.0) * amount

    x = images.float()
    x = x * factor(config.brightness)
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = (x - mean) * factor(config.contrast) + mean
    grey = (x * torch.tensor([0.299, 0.587, 0.114])).sum(dim=-1, keepdim=True)
    x = (x - grey) * factor(config.saturation) + grey
    return x.round_().clamp_(0, 255).to(torch.uint8)
