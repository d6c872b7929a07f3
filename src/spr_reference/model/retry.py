"""A recovery that changes the retry: after a rewind, the policy samples its answers.

A rewind brings the arm back to where the episode started, and a greedy policy then sees the
scene it failed on and plans the same grasp again (docs/results.md, stack: every retry after a
calibrated rewind failed the way the first try did). :class:`SampledRetry` wraps an
:class:`~spr_reference.model.SPRPolicy`: until the first rewind it answers greedily, exactly as
the bare policy (the episode is the same step for step); from the first query under the rewind
instruction on, every answer is drawn from the model's own distribution at ``temperature``, from a
generator seeded with the episode's seed, so the retry tries another plan and the episode still
reproduces.

Example:
    >>> from spr_reference.model import SPRPolicy  # doctest: +SKIP
    >>> policy = SampledRetry(SPRPolicy.pretrained("stack"), seed=7)  # doctest: +SKIP
    >>> # or, in the evaluation: spr eval --policies spr+cal_stall+retry-sample ...
    >>> run_episode(env, policy, monitor)  # doctest: +SKIP
"""

from __future__ import annotations

import math
from typing import Any

import torch

from progress_monitor import REWIND_INSTRUCTION
from spr_reference.model.policy import SPROutput, SPRPolicy

__all__ = ["SampledRetry"]


class SampledRetry:
    """An :class:`SPRPolicy` that answers greedily until a rewind and samples from then on.

    Args:
        policy: the policy to wrap (shared: the wrapper holds no copy of the network).
        rewind_instruction: the instruction the monitor rewinds with (the monitor config's
            ``rewind.instruction``); the first query under it starts the sampling.
        temperature: the temperature of the answers after the rewind (``> 0``; ``1``, the
            default, draws from the model's own distribution).
        seed: seeds the draws; :meth:`reset` restarts the generator, so an episode's answers
            depend only on its observations and this seed.

    Raises:
        ValueError: a temperature that is not a finite number ``> 0``.
    """

    def __init__(
        self,
        policy: SPRPolicy,
        *,
        rewind_instruction: str = REWIND_INSTRUCTION,
        temperature: float = 1.0,
        seed: int = 0,
    ) -> None:
        if not (temperature > 0 and math.isfinite(temperature)):
            raise ValueError(f"temperature must be a finite number > 0, actual value: {temperature!r}")
        self.policy = policy
        self.rewind_instruction = rewind_instruction
        self.temperature = float(temperature)
        self.seed = int(seed)
        self.generator = torch.Generator()
        self.rewound = False
        self.reset()

    def reset(self) -> None:
        """A new episode: greedy again, and the generator back at ``seed``."""
        self.policy.reset()
        self.generator.manual_seed(self.seed)
        self.rewound = False

    def __call__(self, observation: Any, instruction: str) -> SPROutput:
        """Answer one query: greedily before the first rewind, sampled from it on."""
        if instruction == self.rewind_instruction:
            self.rewound = True
        if not self.rewound:
            return self.policy(observation, instruction)
        return self.policy(observation, instruction, temperature=self.temperature, generator=self.generator)

    def __repr__(self) -> str:
        return f"SampledRetry({self.policy!r}, temperature={self.temperature}, seed={self.seed})"
