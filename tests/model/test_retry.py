"""SampledRetry: greedy until the first rewind query, then answers drawn from a seeded generator."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import pytest

from progress_monitor import REWIND_INSTRUCTION
from spr_reference.model.data import Sample
from spr_reference.model.policy import SPRPolicy
from spr_reference.model.retry import SampledRetry


def _texts(policy, observations, instructions) -> list[str]:
    return [policy(obs, instr).text for obs, instr in zip(observations, instructions, strict=True)]


def test_the_answers_are_greedy_until_the_rewind_and_reproducible_after(
    trained: Path, samples: list[Sample]
) -> None:
    bare = SPRPolicy.from_checkpoint(trained, threads=1)
    observations = [SimpleNamespace(image=s.image, wrist_image=None) for s in samples[:12]]
    task = samples[0].instruction
    before = _texts(bare, observations[:4], [task] * 4)
    instructions = [task] * 4 + [REWIND_INSTRUCTION] * 2 + [task] * 6
    greedy = _texts(bare, observations, instructions)

    hot = SampledRetry(bare, temperature=50.0, seed=3)
    first = _texts(hot, observations, instructions)
    assert first[:4] == before == greedy[:4]  # nothing changes before the rewind
    assert hot.rewound and first[4:] != greedy[4:]
    hot.reset()  # a new episode: greedy again, the same draws again
    assert not hot.rewound
    assert _texts(hot, observations, instructions) == first
    other = SampledRetry(bare, temperature=50.0, seed=4)
    assert _texts(other, observations, instructions)[4:] != first[4:]
    # without a rewind query the wrapper is the bare policy
    never = SampledRetry(bare, temperature=50.0, seed=3)
    assert _texts(never, observations, [task] * 12) == _texts(bare, observations, [task] * 12)


def test_a_cold_retry_answers_as_the_greedy_policy(trained: Path, samples: list[Sample]) -> None:
    bare = SPRPolicy.from_checkpoint(trained, threads=1)
    observations = [SimpleNamespace(image=s.image, wrist_image=None) for s in samples[:6]]
    instructions = ["go home"] * 2 + [samples[0].instruction] * 4
    cold = SampledRetry(bare, rewind_instruction="go home", temperature=1e-6, seed=0)
    assert _texts(cold, observations, instructions) == _texts(bare, observations, instructions)


@pytest.mark.parametrize("temperature", [0.0, -1.0, float("nan"), float("inf")])
def test_a_retry_temperature_must_be_positive(trained: Path, temperature: float) -> None:
    bare = SPRPolicy.from_checkpoint(trained, threads=1)
    with pytest.raises(ValueError, match=re.escape("temperature must be a finite number > 0, actual value:")):
        SampledRetry(bare, temperature=temperature)
