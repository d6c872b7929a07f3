"""The trained policy drives the harness runner (needs the simulation extra)."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest

pytestmark = pytest.mark.sim

if importlib.util.find_spec("robosuite") is None or importlib.util.find_spec("libero") is None:
    pytest.skip("the simulation extra is not installed (pip install -e '.[sim]')", allow_module_level=True)


def test_policy_runs_closed_loop_in_lift(trained: Path) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from progress_monitor import ProgressMonitor
    from spr_reference.loop.runner import run_episode
    from spr_reference.model.policy import SPRPolicy
    from spr_reference.sim.env import EnvConfig, make_env

    env = make_env("lift", EnvConfig(image_size=96))
    try:
        result = run_episode(
            env, SPRPolicy.from_checkpoint(trained, threads=1), ProgressMonitor(), max_steps=12
        )
    finally:
        env.close()
    assert result.steps == 12
    assert result.queries and all(q.plan is not None and q.parse_error is None for q in result.queries)


def test_the_log_holds_the_models_decoded_text_and_the_monitors_reading(
    trained: Path, tmp_path: Path
) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from progress_monitor import MonitorConfig, ProgressMonitor, iter_episodes, parse_plan
    from spr_reference.eval.episode import write_episode_log
    from spr_reference.loop.runner import run_episode
    from spr_reference.model.policy import SPRPolicy
    from spr_reference.sim.env import EnvConfig, make_env

    policy = SPRPolicy.from_checkpoint(trained, threads=1)
    outputs = []

    def recording(observation, instruction):
        outputs.append(policy(observation, instruction))
        return outputs[-1]

    env = make_env("lift", EnvConfig(image_size=96))
    try:
        result = run_episode(env, recording, ProgressMonitor(MonitorConfig.preset("paper")), max_steps=12)
    finally:
        env.close()
    log = write_episode_log(tmp_path / "log.jsonl", "e0", "lift the cube", result)
    (episode,) = iter_episodes([log])
    assert len(episode.queries) == len(result.queries) == len(outputs) > 0
    for logged, query, out in zip(episode.queries, result.queries, outputs, strict=True):
        assert logged.answer == query.text == out.text == policy.tokenizer.decode(out.ids)
        assert query.plan is query.decision.plan  # the monitor's reading, not a second parse
        assert logged.plan == query.plan == parse_plan(logged.answer, action_decoder=policy.decoder)
