"""Inference: a trained checkpoint as a policy of the harness runner.

``SPRPolicy(observation, instruction)`` encodes the image(s) and instruction, decodes a
constrained answer, and returns an :class:`SPROutput`: the model's text, its
:class:`~progress_monitor.Plan` (its ``actions`` un-normalised with the dataset's q01/q99 by
:class:`progress_monitor.ActionDecoder`) and the action chunk as a ``(K, 7)`` array.

The answer travels once (:func:`read_answer`): the decoded ids are read into the plan and the
action bins one time; the text is the rendering of those same ids (``SPRTokenizer.decode``), and
is not parsed back: ``parse_plan(text, action_decoder=...)`` equals the plan (tested). The runner
hands ``answer`` (the plan, which carries the count's probability the text cannot hold) to the
monitor, whose reading (``Decision.plan``) is logged beside ``text``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from progress_monitor import ActionDecoder, Plan
from spr_reference.model.checkpoint import Checkpoint, load_checkpoint
from spr_reference.model.checkpoint_files import checkpoint_filename
from spr_reference.model.decoding import decode_answer
from spr_reference.model.grammar import Grammar
from spr_reference.model.network import resize_uint8
from spr_reference.model.tokenizer import SPRTokenizer, token_to_bin

__all__ = ["PRETRAINED", "SPROutput", "SPRPolicy", "gripper_width", "pretrained_path", "read_answer"]

PRETRAINED: dict[str, tuple[str, ...]] = {
    "lift": ("full", "baseline", "no_rewind"),
    "stack": ("full", "baseline"),
    "libero_object": ("full", "baseline"),
}
"""Checkpoints shipped in ``spr_reference/model/checkpoints/``: task (or suite) -> training variants.

Files are ``<task>.safetensors`` (variant ``full``) and ``<task>-<variant>.safetensors``; a
suite's multi-task model (``libero_object``) serves each of its tasks (``libero_object/3``).
"""


def gripper_width(observation: Any) -> float:
    """The distance between the fingers in metres, from ``observation.gripper_qpos`` (the Panda's
    two finger joints: first minus second, as curation reads ``obs/gripper_qpos``).

    Raises:
        ValueError: the observation has no finite two-joint ``gripper_qpos``.
    """
    qpos = getattr(observation, "gripper_qpos", None)
    fingers = None if qpos is None else np.asarray(qpos, dtype=np.float64).reshape(-1)
    if fingers is None or fingers.shape != (2,) or not np.all(np.isfinite(fingers)):
        raise ValueError(
            "this model reads the gripper opening (ModelConfig.gripper_width): the observation needs "
            f"gripper_qpos, two finite finger positions, actual value: {qpos!r}"
        )
    return float(fingers[0] - fingers[1])


def pretrained_path(task: str = "lift", variant: str = "full") -> Path:
    """Path of the shipped checkpoint of ``task`` and ``variant``.

    Raises:
        KeyError: nothing ships for that task or variant; the message lists what does.
    """
    name = task if task in PRETRAINED else task.split("/", 1)[0]
    variant = variant.replace("-", "_")
    if name not in PRETRAINED or variant not in PRETRAINED[name]:
        shipped = [f"{t}:{v}" for t, vs in PRETRAINED.items() for v in vs]
        raise KeyError(f"no shipped checkpoint for task {task!r}, variant {variant!r}; shipped: {shipped}")
    return Path(__file__).resolve().parent / "checkpoints" / checkpoint_filename(name, variant)


@dataclass(frozen=True)
class SPROutput:
    """One query's result.

    Attributes:
        text: the model's answer text: its ids rendered (actions as ``<ACT_k>`` tokens).
        plan: the plan read from the ids, with continuous actions and ``count_confidence``: the softmax
            probability the model gave its count token (``None`` for a model without a count).
        actions: the action chunk ``(K, 7)`` (zeros ``(0, 7)`` for a model without actions).
        ids: the answer token ids.
    """

    text: str
    plan: Plan
    actions: NDArray[np.float64]
    ids: tuple[int, ...]

    @property
    def answer(self) -> Plan:
        """What the harness runner gives the monitor: the plan."""
        return self.plan


def read_answer(
    tokenizer: SPRTokenizer,
    decoder: ActionDecoder,
    ids: Sequence[int],
    count_confidence: float | None = None,
) -> tuple[str, Plan]:
    """The text and the plan of one decoded id sequence, read once.

    The ids are read (``SPRTokenizer.decode_answer``) into the plan and the action bins; the bins
    become actions through ``decoder`` (what :func:`~progress_monitor.parse_plan` does with the
    ``<ACT_k>`` tokens of the text); the text is those ids rendered. Nothing is formatted and
    parsed back.

    Args:
        tokenizer: the model's tokenizer.
        decoder: the action decoder (bins -> un-normalised actions).
        ids: the answer ids (``<bos>`` optional; reading stops at ``<eos>``).
        count_confidence: the probability the model gave its count token, kept on the plan.

    Raises:
        TokenizerError: the ids are not a well-formed answer.
        PlanError: an action row does not fit ``decoder`` (its length is not q01's).
    """
    answer = tokenizer.decode_answer(ids)
    actions = None if answer.bins is None else tuple(decoder.decode_bins(row) for row in answer.bins)
    plan = replace(answer.plan, actions=actions, count_confidence=count_confidence)
    return answer.text, plan


class SPRPolicy:
    """A trained SPR model behind the ``policy(observation, instruction)`` interface.

    Args:
        checkpoint: a loaded checkpoint (see :meth:`from_checkpoint`).
        threads: torch threads used for each query (``None``: leave torch's setting). One thread
            is the default: on a shared 2-core machine a second thread mostly waits for a core.

    Example:
        >>> policy = SPRPolicy.from_checkpoint("out/model.safetensors")  # doctest: +SKIP
        >>> out = policy(observation, "lift the red cube")  # doctest: +SKIP
        >>> out.plan.count, out.actions.shape  # doctest: +SKIP
        (1, (8, 7))
    """

    def __init__(self, checkpoint: Checkpoint, *, threads: int | None = 1) -> None:
        self.checkpoint = checkpoint
        self.net = checkpoint.net.eval()
        self.tokenizer: SPRTokenizer = checkpoint.tokenizer
        self.grammar = Grammar(self.tokenizer, checkpoint.config.answer)
        stats = checkpoint.stats
        self.decoder = ActionDecoder(token_to_bin=token_to_bin, q01=stats.q01, q99=stats.q99, mask=stats.mask)
        self.threads = threads

    @classmethod
    def from_checkpoint(cls, path: str | Path, *, threads: int | None = 1) -> SPRPolicy:
        """Load a policy; raises :class:`~spr_reference.model.errors.CheckpointError` naming the file."""
        return cls(load_checkpoint(path), threads=threads)

    @classmethod
    def pretrained(cls, task: str = "lift", variant: str = "full", *, threads: int | None = 1) -> SPRPolicy:
        """The checkpoint shipped inside the package for ``task`` (see ``docs/model.md`` section 8).

        ``variant``: ``full`` (the SPR model), or ``baseline`` / ``no_rewind`` where they ship
        (:data:`PRETRAINED`).

        Raises:
            KeyError: no checkpoint ships for ``task`` / ``variant``; the message lists those that do.
        """
        path = pretrained_path(task, variant)
        return cls.from_checkpoint(path, threads=threads)

    def reset(self) -> None:
        """Nothing to clear: the model is stateless across queries."""

    def _image(self, image: Any) -> torch.Tensor:
        arr = np.ascontiguousarray(np.asarray(image, dtype=np.uint8))
        if arr.ndim != 3 or arr.shape[2] != 3:
            raise ValueError(f"an image must be (H, W, 3) uint8, actual shape: {arr.shape}")
        return resize_uint8(torch.from_numpy(arr)[None], self.checkpoint.config.image_size)

    def __call__(
        self,
        observation: Any,
        instruction: str,
        *,
        temperature: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> SPROutput:
        """Answer one query.

        Args:
            observation: an object with ``image`` (and ``wrist_image`` for wrist models,
                ``gripper_qpos`` for ``gripper_width`` models), or the ``(H, W, 3)`` uint8 image itself.
            instruction: the instruction (the task's, or the rewind instruction).
            temperature: ``0`` decodes greedily (the default); above, each choice is drawn at
                that temperature from ``generator`` (see :func:`decode_answer`).
            generator: the seeded generator for ``temperature > 0``.
        """
        if self.threads is not None and torch.get_num_threads() != self.threads:
            torch.set_num_threads(self.threads)
        image = getattr(observation, "image", observation)
        if image is None:
            raise ValueError("the observation has no image: run the harness with render=True")
        wrist = None
        if self.checkpoint.config.wrist:
            wrist_image = getattr(observation, "wrist_image", None)
            if wrist_image is None:
                raise ValueError(
                    "the observation has no wrist image, which this model needs (EnvConfig(wrist=True))"
                )
            wrist = self._image(wrist_image)
        gripper = None
        if self.checkpoint.config.gripper_width:
            gripper = torch.tensor([gripper_width(observation)])
        instr = torch.tensor([self.tokenizer.text_ids(instruction) or [0]])
        ids, count_probability = decode_answer(
            self.net,
            self.grammar,
            self._image(image),
            instr,
            wrist,
            temperature=temperature,
            generator=generator,
            gripper=gripper,
        )
        text, plan = read_answer(self.tokenizer, self.decoder, ids, count_probability)
        actions = np.asarray(plan.actions if plan.actions else np.zeros((0, 7)), dtype=np.float64)
        return SPROutput(text, plan, actions, tuple(ids))
