"""The README's reference-system commands chain: collect -> curate -> train -> eval, on tiny sizes.

The commands are the README's (same subcommands, same flags, defaults where the README leaves
them out) with sizes cut down: 2 demos, a tiny model trained for 2 steps, one short episode.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

pytestmark = [pytest.mark.sim, pytest.mark.slow]


def test_the_readme_pipeline_chains_from_collect_to_paired_eval(sim_demos: Path, tmp_path: Path) -> None:
    pytest.importorskip("torch")
    pytest.importorskip("safetensors")
    from spr_reference.cli import main
    from spr_reference.model.config import ModelConfig, TrainConfig
    from spr_reference.model.grammar import AnswerSpec

    # spr collect --task lift --episodes 2 --out demos.hdf5: the sim_demos fixture, with collect's defaults
    out, run, ckpt, results = (tmp_path / name for name in ("out", "run", "ckpt", "results"))
    assert main(["curate", str(sim_demos), str(out), "--quiet"]) == 0
    tiny = ModelConfig(image_size=32, channels=(8, 16), grid=4, d_model=32, layers=1, heads=2,
                       answer=AnswerSpec(chunk=2))  # fmt: skip
    train = TrainConfig(model=tiny, steps=2, batch_size=8, val_fraction=0.0, warmup_steps=0, threads=1,
                        checkpoint_every=10)  # fmt: skip
    config = tmp_path / "cfg.json"
    config.write_text(train.model_dump_json())
    assert main(["train", "--data", str(out), "--config", str(config), "--out", str(run), "--quiet"]) == 0
    ckpt.mkdir()
    shutil.copy(run / "model.safetensors", ckpt / "lift.safetensors")  # the README's `cp`
    argv = ["eval", "--tasks", "lift", "--suite", "nominal", "--policies", "spr,spr+no-monitor"]
    argv += ["--checkpoints", str(ckpt), "--episodes", "1", "--max-steps", "16", "--backend", "serial"]
    assert main([*argv, "--out", str(results), "--quiet"]) == 0
    report = json.loads((results / "results.json").read_text())
    assert sorted((r["task"], r["policy"], r["n"]) for r in report["success"]) == [
        ("lift", "spr", 1),
        ("lift", "spr+no-monitor", 1),
    ]
    # the monitored policy is paired with the same weights run without the monitor
    (stats,) = report["rewinds"]
    assert (stats["policy"], stats["paired"]) == ("spr", 1)
