"""Training: samples -> token sequences -> teacher-forced cross-entropy on the real choices.

Only positions where the grammar leaves a choice count in the loss (forced markers teach
nothing). The batch order is a function of ``(seed, step)``, so a resumed run sees exactly the
batches an uninterrupted one would. Checkpoints go to ``<out>/checkpoints/step-NNNNNN.safetensors``
(the last ``keep_checkpoints`` kept) and the final model to ``<out>/model.safetensors``.

A resumed run keeps the ``metrics.jsonl`` records up to its checkpoint's step (rewritten
atomically at each validation) and removes temporary files a killed run left; a run that must not
resume (``resume=False``) refuses a folder that already holds one, so two runs never mix.

Over 400 lines: encoding, the loss, validation and the resumable loop are one run's contract
(what a checkpoint's step means, which batches it saw); split apart, resuming would span files.
"""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from progress_monitor import BIN_CENTERS
from progress_monitor.atomic import atomic_write, remove_stale_temps
from spr_reference.model.augment import augment_batch, step_generator
from spr_reference.model.checkpoint import load_checkpoint, load_optimizer, optimizer_path, save_checkpoint
from spr_reference.model.checkpoint_files import file_sha256
from spr_reference.model.config import TrainConfig
from spr_reference.model.data import ActionStats, Sample, check_sample, variant_plan
from spr_reference.model.errors import ModelError, TokenizerError
from spr_reference.model.grammar import ACT, COUNT, Grammar
from spr_reference.model.network import SPRNet, resize_uint8
from spr_reference.model.tokenizer import SPRTokenizer
from spr_reference.model.vocab import ACT_BASE, NUM_BASE, PAD

__all__ = ["EncodedSet", "TrainResult", "encode_samples", "train"]

_POINT_KINDS = (4, 5, 6, 7, 8, 9, 10, 11, 12)  # GX .. AFTER_TRAJ: the states that predict a coordinate
_CENTERS = torch.tensor(BIN_CENTERS)


@dataclass
class EncodedSet:
    """Samples as tensors and token lists, ready to batch."""

    images: torch.Tensor
    wrist: torch.Tensor | None
    gripper: torch.Tensor | None
    instructions: list[list[int]]
    answers: list[list[int]]
    slots: list[list[int]]
    choices: list[list[bool]]
    rewind: list[bool]

    def __len__(self) -> int:
        return len(self.answers)

    def batch(self, index: Sequence[int], max_instruction: int) -> dict[str, torch.Tensor | None]:
        """A padded batch of the samples at ``index``."""
        la = max(len(self.answers[i]) for i in index)
        li = min(max_instruction, max(max(len(self.instructions[i]) for i in index), 1))
        answers = torch.full((len(index), la), PAD, dtype=torch.long)
        slots = torch.zeros((len(index), la - 1), dtype=torch.long)
        choice = torch.zeros((len(index), la - 1), dtype=torch.bool)
        instr = torch.full((len(index), li), PAD, dtype=torch.long)
        for row, i in enumerate(index):
            a = self.answers[i]
            answers[row, : len(a)] = torch.tensor(a)
            slots[row, : len(a) - 1] = torch.tensor(self.slots[i])
            choice[row, : len(a) - 1] = torch.tensor(self.choices[i])
            ins = self.instructions[i][:li]
            instr[row, : len(ins)] = torch.tensor(ins, dtype=torch.long)
        idx = torch.tensor(list(index))
        return {
            "images": self.images[idx],
            "wrist": None if self.wrist is None else self.wrist[idx],
            "gripper": None if self.gripper is None else self.gripper[idx],
            "instr": instr,
            "instr_valid": instr != PAD,
            "inputs": answers[:, :-1],
            "targets": answers[:, 1:],
            "slots": slots,
            "choice": choice,
        }


def encode_samples(
    samples: Sequence[Sample],
    tok: SPRTokenizer,
    grammar: Grammar,
    stats: ActionStats,
    variant: str,
    *,
    wrist: bool = False,
    gripper_width: bool = False,
    image_size: int | None = None,
    render_samples: int | None = None,
) -> EncodedSet:
    """Encode samples for one variant (images resized once to ``image_size``).

    Raises:
        ModelError: naming the first sample that does not fit the answer spec.
    """
    spec = grammar.spec
    instructions, answers, slots, choices, rewind = [], [], [], [], []
    for n, s in enumerate(samples):
        try:
            check_sample(s, depth_tokens=spec.depth_tokens, wrist=wrist, render_samples=render_samples,
                         gripper_width=gripper_width)  # fmt: skip
            plan = variant_plan(s.plan, variant, depth=spec.depth_tokens > 0)
            bins = None
            if spec.chunk:
                acts = np.asarray(s.actions, dtype=np.float64)
                if len(acts) < spec.chunk:  # the end of a demo: hold the last action
                    acts = np.concatenate([acts, np.repeat(acts[-1:], spec.chunk - len(acts), axis=0)])
                bins = stats.to_bins(acts[: spec.chunk])
            ids = tok.encode_plan(plan, bins)
            slot, choice = grammar.walk(ids)
        except (TokenizerError, ValueError) as err:
            raise ModelError(f"sample {n} ({s.meta}) does not fit the answer spec: {err}") from None
        instructions.append(tok.text_ids(s.instruction))
        answers.append(ids)
        slots.append(slot)
        choices.append(choice)
        rewind.append(s.rewind)
    images = torch.from_numpy(np.stack([s.image for s in samples]))
    wrist_images = torch.from_numpy(np.stack([s.wrist_image for s in samples])) if wrist else None
    if image_size is not None:
        images = resize_uint8(images, image_size)
        wrist_images = None if wrist_images is None else resize_uint8(wrist_images, image_size)
    gripper = (
        torch.tensor([float(s.gripper_width or 0.0) for s in samples], dtype=torch.float32)
        if gripper_width
        else None
    )
    return EncodedSet(images, wrist_images, gripper, instructions, answers, slots, choices, rewind)


def _loss(net: SPRNet, batch: dict[str, Any]) -> tuple[torch.Tensor, torch.Tensor]:
    logits = net(
        batch["images"],
        batch["wrist"],
        batch["instr"],
        batch["inputs"],
        batch["slots"],
        batch["instr_valid"],
        batch.get("gripper"),
    )
    choice = batch["choice"]
    loss = F.cross_entropy(logits[choice], batch["targets"][choice])
    return loss, logits


@torch.no_grad()
def evaluate(
    net: SPRNet, data: EncodedSet, batches: list[list[int]], max_instruction: int
) -> dict[str, float]:
    """Teacher-forced validation metrics.

    ``token_accuracy`` over choice positions; ``count_accuracy``; ``point_error_px`` (mean absolute
    coordinate error on the 256 grid, argmax over numbers); ``action_error`` (mean absolute error
    of the bin centres, normalised units).
    """
    net.eval()
    totals: dict[str, list[float]] = {"loss": [], "tok": [], "count": [], "point": [], "action": []}
    for index in batches:
        batch = data.batch(index, max_instruction)
        loss, logits = _loss(net, batch)
        totals["loss"].append(float(loss))
        choice, targets, kinds = batch["choice"], batch["targets"], batch["slots"] // 16
        pred = logits.argmax(-1)
        totals["tok"] += (pred[choice] == targets[choice]).float().tolist()
        count = choice & (kinds == COUNT)
        totals["count"] += (pred[count] == targets[count]).float().tolist()
        is_num = (targets >= NUM_BASE) & (targets < NUM_BASE + 256)
        point = choice & is_num & torch.isin(kinds, torch.tensor(_POINT_KINDS))
        if point.any():
            num_pred = logits[point][:, NUM_BASE : NUM_BASE + 256].argmax(-1)
            totals["point"] += (num_pred - (targets[point] - NUM_BASE)).abs().float().tolist()
        act = choice & (kinds == ACT)
        if act.any():
            bin_pred = logits[act][:, ACT_BASE : ACT_BASE + len(BIN_CENTERS)].argmax(-1)
            err = (_CENTERS[bin_pred] - _CENTERS[targets[act] - ACT_BASE]).abs()
            totals["action"] += err.tolist()
    net.train()

    def mean(values: list[float]) -> float:
        return float(np.mean(values)) if values else float("nan")

    return {"val_loss": mean(totals["loss"]), "token_accuracy": mean(totals["tok"]),
            "count_accuracy": mean(totals["count"]), "point_error_px": mean(totals["point"]),
            "action_error": mean(totals["action"])}  # fmt: skip


@dataclass
class TrainResult:
    """What :func:`train` did."""

    model_path: Path
    steps: int
    losses: list[float]
    metrics: dict[str, float]
    samples_per_second: float


def _order(seed: int, step: int, n: int, batch: int) -> list[int]:
    per_epoch = max(1, n // batch)
    epoch, within = divmod(step, per_epoch)
    perm = torch.randperm(n, generator=torch.Generator().manual_seed(seed * 1_000_003 + epoch))
    return perm[within * batch : within * batch + batch].tolist() if n >= batch else perm.tolist()


def latest_checkpoint(out: Path) -> Path | None:
    """The checkpoint with the highest step under ``out/checkpoints`` (``None`` if none)."""
    found = sorted((out / "checkpoints").glob("step-*.safetensors"))
    found = [p for p in found if re.fullmatch(r"step-\d+\.safetensors", p.name)]
    return found[-1] if found else None


def _previous_run(out: Path) -> str | None:
    """What of a training run ``out`` holds (``None``: nothing)."""
    found = [name for name in ("model.safetensors", "metrics.jsonl") if (out / name).exists()]
    if latest_checkpoint(out) is not None:
        found.append("checkpoints/")
    return ", ".join(found) or None


def _kept_metrics(path: Path, upto: int) -> list[str]:
    """The lines of ``metrics.jsonl`` for steps up to ``upto`` (a torn or foreign line is dropped)."""
    if upto <= 0 or not path.is_file():
        return []
    kept = []
    for line in path.read_bytes().decode("utf-8", errors="replace").splitlines():
        try:
            step = json.loads(line).get("step")
        except (ValueError, RecursionError, AttributeError):
            continue
        if isinstance(step, int) and 0 < step <= upto:
            kept.append(line)
    return kept


def train(
    samples: Sequence[Sample],
    config: TrainConfig,
    out: str | Path,
    *,
    resume: bool = True,
    init: str | Path | None = None,
    log: Callable[[str], None] = print,
) -> TrainResult:
    """Train a model on ``samples``; resumes from the latest checkpoint under ``out`` if asked.

    Args:
        samples: the training samples (forward and rewind).
        config: the training config.
        out: output folder (checkpoints, ``model.safetensors``, ``metrics.jsonl``).
        resume: continue from ``out/checkpoints`` when a checkpoint is there.
        init: fine-tune: start from this checkpoint's weights, tokenizer and action statistics
            (training or float16 export; its model config must be the one ``config`` trains)
            instead of a fresh network. A run resumed from ``out/checkpoints`` ignores it.
        log: where progress lines go.

    Raises:
        ModelError: no samples, a run already in ``out`` with ``resume=False``, or a checkpoint
            (``init`` or the one resumed) trained with another model config.
        CheckpointError: ``init`` is missing or unreadable (the message names the file).
    """
    out = Path(out)
    if not resume and (used := _previous_run(out)) is not None:
        raise ModelError(
            f"{out} already holds a training run ({used}); train into a new folder, "
            "or resume it (without --no-resume)"
        )
    out.mkdir(parents=True, exist_ok=True)
    for stale in (*remove_stale_temps(out), *remove_stale_temps(out / "checkpoints")):
        log(f"removed {stale} (left by an interrupted run)")
    torch.set_num_threads(config.threads)
    model_config = config.model_for_variant()
    if config.variant == "no_rewind":
        samples = [s for s in samples if not s.rewind]
    if config.max_samples is not None:
        samples = list(samples)[: config.max_samples]
    if not samples:
        raise ModelError("no training samples")
    start_step, previous = 0, latest_checkpoint(out) if resume else None
    if previous is not None:
        ckpt = load_checkpoint(previous)
        tok, stats, net = ckpt.tokenizer, ckpt.stats, ckpt.net
        if ckpt.config != model_config:
            raise ModelError(f"{previous} was trained with another model config; use a new output folder")
        start_step = int(ckpt.info.get("step", 0))
        log(f"resuming from {previous} (step {start_step})")
        init_info = ckpt.info.get("init")
    elif init is not None:
        base = load_checkpoint(init)
        if base.config != model_config:
            raise ModelError(
                f"{init} was trained with another model config than this training config's; "
                "fine-tuning needs the same network"
            )
        tok, stats, net = base.tokenizer, base.stats, base.net
        init_info = {"file": Path(init).name, "sha256": file_sha256(init)}
        log(f"fine-tuning from {init} (step {base.info.get('step', '?')} of its own run)")
    else:
        init_info = None
        texts = [s.instruction for s in samples]
        texts += [st.description for s in samples for st in (s.plan.subtasks or ()) if st.description]
        tok = SPRTokenizer.build(texts, min_count=config.min_word_count)
        stats = ActionStats.fit(np.concatenate([np.asarray(s.actions) for s in samples]))
        with torch.random.fork_rng():  # scoped: the global generator is restored afterwards
            torch.manual_seed(config.seed)
            net = SPRNet(model_config, tok.vocab_size)
    grammar = Grammar(tok, model_config.answer)
    data = encode_samples(
        samples,
        tok,
        grammar,
        stats,
        config.variant,
        wrist=model_config.wrist,
        gripper_width=model_config.gripper_width,
        image_size=model_config.image_size,
        render_samples=model_config.render_samples,
    )
    n_val = int(len(data) * config.val_fraction)
    perm = torch.randperm(len(data), generator=torch.Generator().manual_seed(config.seed)).tolist()
    val_idx, train_idx = perm[:n_val], perm[n_val:]
    val_batches = [val_idx[i : i + config.batch_size] for i in range(0, len(val_idx), config.batch_size)]
    val_batches = val_batches[: config.val_batches]
    net.train()
    optimizer = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    if previous is not None and optimizer_path(previous).is_file():
        load_optimizer(previous, optimizer)

    def lr_at(step: int) -> float:
        if step < config.warmup_steps:
            return config.lr * (step + 1) / config.warmup_steps
        progress = (step - config.warmup_steps) / max(1, config.steps - config.warmup_steps)
        return config.lr * 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))

    log(
        f"{len(train_idx)} train / {len(val_idx)} val samples, {net.num_parameters():,} parameters, "
        f"vocabulary {tok.vocab_size}, variant {config.variant}"
    )
    losses: list[float] = []
    metrics: dict[str, float] = {}

    def run_info(step: int) -> dict[str, Any]:  # what every checkpoint of this run records
        info = {"step": step, "variant": config.variant, "metrics": metrics, "train": config.model_dump()}
        return info if init_info is None else {**info, "init": init_info}

    metric_lines = _kept_metrics(out / "metrics.jsonl", start_step)
    bar = _progress(range(start_step, config.steps), config.progress)
    t0, seen = time.perf_counter(), 0
    for step in bar:
        index = [train_idx[i] for i in _order(config.seed, step, len(train_idx), config.batch_size)]
        for group in optimizer.param_groups:
            group["lr"] = lr_at(step)
        batch = data.batch(index, model_config.max_instruction_tokens)
        if config.augment is not None:
            batch = augment_batch(batch, config.augment, step_generator(config.seed, step))
        loss, _ = _loss(net, batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), config.grad_clip)
        optimizer.step()
        losses.append(float(loss.detach()))
        seen += len(index)
        if hasattr(bar, "set_postfix"):
            bar.set_postfix(loss=f"{losses[-1]:.3f}")
        done = step + 1
        if val_batches and (done % config.val_every == 0 or done == config.steps):
            metrics = evaluate(net, data, val_batches, model_config.max_instruction_tokens)
            record = {"step": done, "train_loss": float(np.mean(losses[-50:])), **metrics}
            record = {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in record.items()}
            metric_lines.append(json.dumps(record))
            atomic_write(out / "metrics.jsonl", "\n".join(metric_lines) + "\n")
            log(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in record.items()))
        if done % config.checkpoint_every == 0 or done == config.steps:
            save_checkpoint(
                out / "checkpoints" / f"step-{done:06d}.safetensors",
                net,
                tok,
                stats,
                info=run_info(done),
                optimizer=optimizer,
            )
            _prune(out, config.keep_checkpoints)
    elapsed = time.perf_counter() - t0
    model_path = save_checkpoint(out / "model.safetensors", net, tok, stats, info=run_info(config.steps))
    return TrainResult(model_path, config.steps, losses, metrics, seen / elapsed if elapsed > 0 else 0.0)


def _prune(out: Path, keep: int) -> None:
    found = sorted((out / "checkpoints").glob("step-*.safetensors"))
    found = [p for p in found if re.fullmatch(r"step-\d+\.safetensors", p.name)]
    for old in found[:-keep]:
        old.unlink(missing_ok=True)
        optimizer_path(old).unlink(missing_ok=True)


def _progress(steps: range, enabled: bool) -> Any:
    if not enabled:
        return steps
    try:
        from tqdm import tqdm
    except ImportError:
        return steps
    return tqdm(steps, initial=steps.start, total=steps.stop, desc="train", dynamic_ncols=True)
