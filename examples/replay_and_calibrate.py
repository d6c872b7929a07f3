"""Offline replay and calibration on logs this script writes itself.

1. Write 200 synthetic rollouts (30% failures: dropped objects, stuck arms) with
   ``RolloutLogWriter``, and a few rollouts in the public SPR per-frame JSON format.
2. Replay two presets over both, and print when they would have fired and how they did.
3. Calibrate the count and stagnation windows and the pixel tolerance, each detector on its own
   with half the budget, so that at most 10% of successful rollouts raise a false alarm
   (split-conformal guarantee with Bonferroni), with a seeded 30% hold-out.
4. Replay the calibrated config (the same JSON ``progress-monitor replay --config`` reads).

The same steps from a shell::

    progress-monitor replay LOGS -c preset:paper -c preset:sprvla --plot timeline.png
    progress-monitor calibrate LOGS --alpha 0.1 --holdout 0.3 --seed 0 --out cfg.json
    progress-monitor replay LOGS --config cfg.json

Run it:  python examples/replay_and_calibrate.py
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from progress_monitor import MonitorConfig, calibrate, iter_episodes
from progress_monitor.cli import main as cli
from progress_monitor.offline import MetricsAccumulator, markdown_table, replay, write_synthetic_log


def write_spr_logs(folder: Path) -> None:
    """Three episodes as the public SPR evaluation logs them (one JSON file per episode)."""
    runs = {"ok": [2, 2, 2, 1, 1, 1, 0], "dropped": [2, 1, 1, 2, 2, 2, 2], "collapsed": [3, 3, 1, 1, 1, 1, 1]}
    for name, counts in runs.items():
        frames = [
            {
                "timestep": 8 * i,
                "subtask_count": c,
                "trajectory": [[100 + 9 * i, 80]],
                "subtask_points": None,
                "reset_mode": False,
                "reset_counter": 0,
                "action": None,
                "done": name == "ok" and i == len(counts) - 1,
            }
            for i, c in enumerate(counts)
        ]
        (folder / f"{name}.json").write_text(json.dumps(frames))


def main() -> None:
    root = Path(tempfile.mkdtemp())
    log = write_synthetic_log(root / "rollouts.jsonl", 200, seed=0)
    (root / "spr").mkdir()
    write_spr_logs(root / "spr")

    configs = {"paper": MonitorConfig.preset("paper"), "sprvla": MonitorConfig.preset("sprvla")}
    print("public SPR logs:")
    for result in replay(iter_episodes([root / "spr"]), configs):
        fired = {name: (f.query if (f := result.first(name)) else None) for name in configs}
        print(f"  {Path(result.episode_id).name:10s} success={result.success!s:5s} first firing: {fired}")

    accumulators = {name: MetricsAccumulator(name) for name in configs}
    for result in replay(iter_episodes([log]), configs):
        for name, acc in accumulators.items():
            first = result.first(name)
            acc.add(
                success=result.success,
                first_detection=None if first is None else first.index,
                queries=result.queries,
            )
    print("\nour logs, presets:\n" + markdown_table([a.result() for a in accumulators.values()]))

    result = calibrate(iter_episodes([log]), alpha=0.1, holdout=0.3, seed=0)
    if result.config is None:
        raise SystemExit(f"calibration found no configuration: {result.notes}")
    cfg = root / "cfg.json"
    cfg.write_text(result.config.model_dump_json(indent=2))
    share = f"alpha/{len(result.detectors)}"
    print(f"\ncalibrated on {result.calibration_successes} successes, {share} per detector:")
    for d in result.detectors:
        kept = d.chosen.config if d.chosen is not None else None
        print(f"  {d.name}: {kept.model_dump(exclude={'type', 'name'}) if kept else d.note}")
    if result.test is not None:
        print("held-out test split:\n" + markdown_table([result.test]))

    print("\nthe calibrated config through the command line:")
    cli(["replay", str(log), "--config", str(cfg), "--firings", "none", "--quiet"])


if __name__ == "__main__":
    main()
