"""The network: CNN image tokens + instruction tokens as a prefix, a causal decoder over the answer.

Sequence layout: ``[image grid tokens][wrist grid tokens][gripper token][instruction tokens][answer
tokens]``; the wrist tokens only with ``ModelConfig.wrist``, the gripper token (the finger distance
through a small MLP) only with ``ModelConfig.gripper_width``.
The prefix attends to itself in full; answer tokens attend to the prefix and causally to earlier
answer tokens. Each answer input adds a learned position and the grammar *slot* embedding (what
is predicted next). The output head is tied to the token embedding. :class:`KVCache` holds keys
and values for incremental decoding.
"""

from __future__ import annotations

import math
from typing import Final

import torch
import torch.nn.functional as F
from torch import nn

from spr_reference.model.config import ModelConfig
from spr_reference.model.grammar import N_SLOTS

__all__ = ["GRIPPER_SCALE", "KVCache", "SPRNet", "prepare_images", "resize_uint8"]

GRIPPER_SCALE: Final = 0.08
"""The gripper input's unit in metres (the Panda's fully open finger distance): inputs are about ``0..1``."""


def resize_uint8(images: torch.Tensor, size: int, batch: int = 256) -> torch.Tensor:
    """uint8 ``(B, H, W, 3)`` images resized to ``(B, size, size, 3)`` (bilinear, antialiased).

    Training data and policy inputs both go through it, so the network sees the same pixels.
    """
    if images.shape[1:3] == (size, size):
        return images
    out = []
    for start in range(0, images.shape[0], batch):
        x = images[start : start + batch].permute(0, 3, 1, 2).float()
        x = F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False, antialias=True)
        out.append(x.round_().clamp_(0, 255).to(torch.uint8).permute(0, 2, 3, 1))
    return torch.cat(out).contiguous()


def prepare_images(images: torch.Tensor, size: int) -> torch.Tensor:
    """uint8 ``(B, H, W, 3)`` images to float ``(B, 3, size, size)`` in ``[-0.5, 0.5]``."""
    x = images.permute(0, 3, 1, 2).float().div_(255.0).sub_(0.5)
    if x.shape[-2:] != (size, size):
        x = F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False, antialias=True)
    return x


class GridTokens(nn.Module):
    """Tokens of CNN features ``(B, C, h, w)``: pooled to ``grid x grid``, projected, positioned.

    The head of every :class:`ConvEncoder`; on its own, the wrist camera's tokens of a model with
    ``ModelConfig.shared_encoder`` (the policy camera's CNN body, its own grid, projection and positions).
    """

    def __init__(self, channels: int, d_model: int, grid: int) -> None:
        super().__init__()
        self._head(channels, d_model, grid)

    def _head(self, channels: int, d_model: int, grid: int) -> None:
        self.grid = grid
        self.proj = nn.Linear(channels, d_model)
        self.pos = nn.Parameter(torch.randn(grid * grid, d_model) * 0.02)

    def tokens(self, features: torch.Tensor) -> torch.Tensor:
        """``(B, grid * grid, d_model)`` tokens of ``features``."""
        f = F.adaptive_avg_pool2d(features, self.grid)
        return self.proj(f.flatten(2).transpose(1, 2)) + self.pos

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.tokens(features)


class ConvEncoder(GridTokens):
    """A small strided CNN ``body`` and its tokens: ``(B, 3, S, S)`` -> ``(B, grid * grid, d_model)``."""

    def __init__(self, channels: tuple[int, ...], d_model: int, grid: int) -> None:
        nn.Module.__init__(self)  # the body first: parameters keep their order (initialisation, state dict)
        layers: list[nn.Module] = []
        c_in = 3
        for i, c_out in enumerate(channels):
            layers += [nn.Conv2d(c_in, c_out, 3, stride=2, padding=1), nn.GroupNorm(8, c_out), nn.GELU()]
            if i >= len(channels) - 2:  # extra capacity at the cheap, low resolutions
                layers += [nn.Conv2d(c_out, c_out, 3, padding=1), nn.GroupNorm(8, c_out), nn.GELU()]
            c_in = c_out
        self.body = nn.Sequential(*layers)
        self._head(c_in, d_model, grid)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.tokens(self.body(x))


class KVCache:
    """Keys and values of every layer, for one decode: ``(B, heads, max_len, head_dim)`` each.

    They are views of one tensor ``kv`` ``(layers, 2, B, heads, max_len, head_dim)``, so a
    layer's keys and values can be written with one copy.
    """

    def __init__(self, layers: int, batch: int, heads: int, max_len: int, head_dim: int) -> None:
        self.kv = torch.zeros(layers, 2, batch, heads, max_len, head_dim)
        self.k = [self.kv[i, 0] for i in range(layers)]
        self.v = [self.kv[i, 1] for i in range(layers)]
        self.length = 0
        self.max_len = max_len


class Block(nn.Module):
    """Pre-norm transformer block."""

    def __init__(self, d: int, heads: int, mlp_ratio: int, dropout: float) -> None:
        super().__init__()
        self.heads = heads
        self.ln1, self.ln2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.qkv = nn.Linear(d, 3 * d)
        self.out = nn.Linear(d, d)
        self.mlp = nn.Sequential(nn.Linear(d, mlp_ratio * d), nn.GELU(), nn.Linear(mlp_ratio * d, d))
        self.drop = nn.Dropout(dropout)

    def forward(
        self, x: torch.Tensor, mask: torch.Tensor | None, cache: KVCache | None = None, layer: int = 0
    ) -> torch.Tensor:
        # Functional calls: the same maths as the modules, without their per-call overhead,
        # which dominates one-token decoding steps on a CPU.
        b, n, d = x.shape
        h = F.layer_norm(x, (d,), self.ln1.weight, self.ln1.bias, self.ln1.eps)
        qkv = F.linear(h, self.qkv.weight, self.qkv.bias).view(b, n, 3, self.heads, d // self.heads)
        q, k, v = qkv.permute(2, 0, 3, 1, 4)
        if cache is not None:
            start = cache.length
            cache.k[layer][:, :, start : start + n] = k
            cache.v[layer][:, :, start : start + n] = v
            k, v = cache.k[layer][:, :, : start + n], cache.v[layer][:, :, : start + n]
        att = F.scaled_dot_product_attention(q, k, v, attn_mask=mask).transpose(1, 2).reshape(b, n, d)
        x = x + self._drop(F.linear(att, self.out.weight, self.out.bias))
        h = F.layer_norm(x, (d,), self.ln2.weight, self.ln2.bias, self.ln2.eps)
        up, down = self.mlp[0], self.mlp[2]
        h = F.linear(F.gelu(F.linear(h, up.weight, up.bias)), down.weight, down.bias)
        return x + self._drop(h)

    def _drop(self, x: torch.Tensor) -> torch.Tensor:
        p = self.drop.p
        return F.dropout(x, p, self.training) if p > 0 and self.training else x


class SPRNet(nn.Module):
    """The reference SPR network (about 1.3M parameters with the defaults).

    Example:
        >>> net = SPRNet(ModelConfig(d_model=32, layers=1, heads=2, channels=(8, 16)), vocab_size=50)
        >>> img = torch.zeros(2, 64, 64, 3, dtype=torch.uint8)
        >>> ids = torch.ones(2, 3, dtype=torch.long)
        >>> net(img, None, ids, ids, ids).shape
        torch.Size([2, 3, 50])
    """

    def __init__(self, config: ModelConfig, vocab_size: int) -> None:
        super().__init__()
        c, d = config, config.d_model
        self.config = c
        self.vocab_size = vocab_size
        self.image = ConvEncoder(c.channels, d, c.grid)
        self.wrist: GridTokens | None = None  # a ConvEncoder of its own, or tokens of the shared body
        if c.wrist:
            own = not c.shared_encoder
            self.wrist = (
                ConvEncoder(c.channels, d, c.wrist_grid)
                if own
                else GridTokens(c.channels[-1], d, c.wrist_grid)
            )
        self.embed = nn.Embedding(vocab_size, d)
        self.instr_pos = nn.Parameter(torch.randn(c.max_instruction_tokens, d) * 0.02)
        self.answer_pos = nn.Parameter(torch.randn(c.max_answer_tokens, d) * 0.02)
        self.slot = nn.Embedding(N_SLOTS, d)
        self.segment = nn.Parameter(torch.randn(4, d) * 0.02)  # image, wrist, instruction, answer
        self.blocks = nn.ModuleList(Block(d, c.heads, c.mlp_ratio, c.dropout) for _ in range(c.layers))
        self.ln = nn.LayerNorm(d)
        nn.init.normal_(self.embed.weight, std=0.02)
        nn.init.normal_(self.slot.weight, std=0.02)
        init_scale(self)
        self.gripper: nn.Sequential | None = None  # drawn last: the other parameters draw as before
        if c.gripper_width:
            self.gripper = nn.Sequential(nn.Linear(1, d), nn.GELU(), nn.Linear(d, d))

    def prefix(
        self,
        images: torch.Tensor,
        wrist: torch.Tensor | None,
        instr: torch.Tensor,
        gripper: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Prefix embeddings ``(B, P, d)`` of uint8 images ``(B, H, W, 3)``, instruction ids ``(B, L)``
        and, for a ``gripper_width`` model, finger distances ``(B,)`` in metres."""
        size = self.config.image_size
        if self.wrist is not None and wrist is None:
            raise ValueError("this model needs a wrist image (ModelConfig.wrist is true)")
        if self.gripper is not None and gripper is None:
            raise ValueError("this model needs the gripper opening (ModelConfig.gripper_width is true)")
        if self.wrist is not None and not isinstance(self.wrist, ConvEncoder):  # one CNN pass, both cameras
            both = self.image.body(torch.cat([prepare_images(images, size), prepare_images(wrist, size)]))
            own, theirs = both.split(images.shape[0])
            parts = [self.image.tokens(own) + self.segment[0], self.wrist.tokens(theirs) + self.segment[1]]
        else:
            parts = [self.image(prepare_images(images, size)) + self.segment[0]]
            if self.wrist is not None:
                parts.append(self.wrist(prepare_images(wrist, size)) + self.segment[1])
        if self.gripper is not None and gripper is not None:
            width = gripper.reshape(-1, 1).to(parts[0].dtype) / GRIPPER_SCALE
            parts.append(self.gripper(width)[:, None])
        li = instr.shape[1]
        parts.append(self.embed(instr) + self.instr_pos[:li] + self.segment[2])
        return torch.cat(parts, dim=1)

    def answer_embed(self, ids: torch.Tensor, slots: torch.Tensor, start: int = 0) -> torch.Tensor:
        """Embeddings of answer tokens at answer positions ``start..``."""
        n = ids.shape[1]
        return self.embed(ids) + self.slot(slots) + self.answer_pos[start : start + n] + self.segment[3]

    def logits(self, h: torch.Tensor) -> torch.Tensor:
        """Token logits of hidden states (the head is the transposed embedding)."""
        ln = self.ln
        return F.linear(F.layer_norm(h, ln.normalized_shape, ln.weight, ln.bias, ln.eps), self.embed.weight)

    def forward(
        self,
        images: torch.Tensor,
        wrist: torch.Tensor | None,
        instr: torch.Tensor,
        answer: torch.Tensor,
        slots: torch.Tensor,
        instr_valid: torch.Tensor | None = None,
        gripper: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Teacher-forced logits ``(B, La, V)`` over the answer positions.

        Args:
            images: uint8 ``(B, H, W, 3)``.
            wrist: uint8 wrist images or ``None``.
            instr: instruction ids ``(B, Li)`` (padded with ``<pad>``).
            answer: answer input ids ``(B, La)``, ``<bos>`` first.
            slots: slot ids ``(B, La)``.
            instr_valid: ``(B, Li)`` true where ``instr`` is not padding (default: all).
            gripper: finger distances ``(B,)`` in metres (``gripper_width`` models only).
        """
        prefix = self.prefix(images, wrist, instr, gripper)
        x = torch.cat([prefix, self.answer_embed(answer, slots)], dim=1)
        b, p, la = x.shape[0], prefix.shape[1], answer.shape[1]
        length = p + la
        pos = torch.arange(length)
        allowed = (pos[None, :] <= pos[:, None]) | (pos[None, :] < p)
        mask = allowed[None, None].expand(b, 1, length, length)
        if instr_valid is not None:
            keys = torch.ones(b, length, dtype=torch.bool)
            keys[:, p - instr.shape[1] : p] = instr_valid
            mask = mask & keys[:, None, None, :]
        for block in self.blocks:
            x = block(x, mask)
        return self.logits(x[:, p:])

    def new_cache(self, batch: int = 1) -> KVCache:
        """An empty key-value cache long enough for a prefix and a full answer."""
        c = self.config
        cameras = c.grid**2 + (c.wrist_grid**2 if c.wrist else 0)
        prefix = cameras + int(c.gripper_width) + c.max_instruction_tokens
        return KVCache(c.layers, batch, c.heads, prefix + c.max_answer_tokens, c.d_model // c.heads)

    def extend(self, x: torch.Tensor, cache: KVCache, *, full_prefix: bool = False) -> torch.Tensor:
        """Run new embeddings ``(B, n, d)`` through the decoder, reading and growing ``cache``."""
        n = x.shape[1]
        if cache.length + n > cache.max_len:
            raise ValueError(f"the answer is longer than the cache ({cache.max_len} positions)")
        mask = None
        if n > 1 and not full_prefix:
            total = cache.length + n
            mask = torch.arange(total)[None, :] <= (cache.length + torch.arange(n))[:, None]
        for i, block in enumerate(self.blocks):
            x = block(x, mask, cache, i)
        cache.length += n
        return x

    def num_parameters(self) -> int:
        """Number of trainable parameters."""
        return sum(p.numel() for p in self.parameters() if p.requires_grad)


def init_scale(net: SPRNet) -> None:
    """Scale residual output projections by ``1/sqrt(2 * layers)`` (GPT-2 initialisation)."""
    scale = 1.0 / math.sqrt(2 * len(net.blocks))
    with torch.no_grad():
        for block in net.blocks:
            block.out.weight.mul_(scale)
            block.mlp[2].weight.mul_(scale)
