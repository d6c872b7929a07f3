"""Statistics: Wilson intervals, success table, drops from nominal, curves, paired rewind stats."""

from __future__ import annotations

import re

import pytest

from spr_reference.eval.stats import rewind_stats, success_curve, success_table, suite_drops, wilson_interval


@pytest.mark.parametrize(
    ("wins", "n", "low", "high"),
    [
        (0, 0, 0.0, 1.0),
        (0, 10, 0.0, 0.2775),
        (10, 10, 0.7225, 1.0),
        (45, 50, 0.7864, 0.9565),
        (25, 50, 0.3664, 0.6336),
        (1, 1, 0.2065, 1.0),
    ],
)
def test_wilson_interval_matches_reference_values(wins: int, n: int, low: float, high: float) -> None:
    lo, hi = wilson_interval(wins, n)
    assert lo == pytest.approx(low, abs=1e-4)
    assert hi == pytest.approx(high, abs=1e-4)


@pytest.mark.parametrize(("wins", "n"), [(-1, 3), (4, 3), (0, -1)])
def test_wilson_interval_rejects_impossible_counts(wins: int, n: int) -> None:
    with pytest.raises(ValueError, match=re.escape(f"actual values: successes={wins}, n={n}")):
        wilson_interval(wins, n)


def _rec(policy: str, suite: str, episode: int, success: bool, *, task: str = "lift", **kw: object) -> dict:
    base = {
        "job_id": f"{task}|{suite}|{policy}|{episode}",
        "task": task,
        "suite": suite,
        "policy": policy,
        "episode": episode,
        "status": "ok",
        "success": success,
        "success_step": 40 + episode if success else None,
        "max_steps": 100,
        "rewinds": 0,
        "recovered": False,
        "monitored": policy == "spr",
        "model_key": "ckpt",
        "resolved": policy,
    }
    base.update(kw)
    return base


def test_success_table_counts_crashes_apart_and_gives_intervals() -> None:
    records = [
        _rec("spr", "nominal", 0, True),
        _rec("spr", "nominal", 1, False),
        {**_rec("spr", "nominal", 2, False), "status": "crashed"},
    ]
    (row,) = success_table(records)
    assert (row["n"], row["successes"], row["crashed"]) == (2, 1, 1)
    assert row["rate"] == 0.5
    assert row["ci_low"] < 0.5 < row["ci_high"]


def test_suite_drops_are_points_below_nominal_on_shared_tasks() -> None:
    records = [_rec("a", "nominal", i, i < 4) for i in range(4)] + [
        _rec("a", "camera", i, i < 1) for i in range(4)
    ]
    drops = {(d["suite"], d["policy"]): d for d in suite_drops(success_table(records))}
    assert drops[("camera", "a")]["drop_pts"] == pytest.approx(75.0)
    assert drops[("nominal", "a")]["drop_pts"] is None


def test_success_curve_counts_success_at_or_before_each_limit() -> None:
    records = [_rec("a", "nominal", 0, True), _rec("a", "nominal", 10, True), _rec("a", "nominal", 1, False)]
    # success steps 40 and 50
    assert success_curve(records, [39, 40, 49, 50, 100]) == {"a": [0.0, 1 / 3, 1 / 3, 2 / 3, 2 / 3]}


def test_success_curve_of_one_suite_ignores_the_others() -> None:
    records = [_rec("a", "nominal", 0, True), _rec("a", "camera", 1, False), _rec("b", "camera", 2, True)]
    assert success_curve(records, [50], suite="camera") == {"a": [0.0], "b": [1.0]}
    assert success_curve(records, [50], suite="nominal") == {"a": [1.0]}
    assert success_curve(records, [50]) == {"a": [0.5], "b": [1.0]}


def test_rewind_stats_pair_monitored_episodes_with_the_same_seed_without_monitor() -> None:
    records = [
        # ep 0: trigger, success; pair succeeded -> unneeded
        _rec("spr", "drop", 0, True, rewinds=1, recovered=True),
        _rec("no-rewind", "drop", 0, True),
        # ep 1: trigger, success; pair failed -> rescued
        _rec("spr", "drop", 1, True, rewinds=2, recovered=True),
        _rec("no-rewind", "drop", 1, False),
        # ep 2: trigger, failure; pair succeeded -> unneeded and lost
        _rec("spr", "drop", 2, False, rewinds=1),
        _rec("no-rewind", "drop", 2, True),
        # ep 3: no trigger
        _rec("spr", "drop", 3, True),
        _rec("no-rewind", "drop", 3, True),
    ]
    (stats,) = rewind_stats(records)
    assert stats["policy"] == "spr"
    assert stats["triggers_per_episode"] == pytest.approx(4 / 4)
    assert stats["episodes_with_trigger"] == 3
    assert stats["recovered_after_rewind"] == 2
    assert stats["paired"] == 4
    # unneeded: the pair succeeded without a rewind (episodes 0 and 2); lost is the harmful subset
    assert (stats["unneeded_trigger_episodes"], stats["rescued"], stats["lost"]) == (2, 1, 1)


def test_rewind_stats_without_pairs_say_so() -> None:
    (stats,) = rewind_stats([_rec("spr", "drop", 0, True, rewinds=1, recovered=True)])
    assert stats["paired"] == 0
    assert stats["unneeded_trigger_episodes"] is None


A, B = "a" * 64, "b" * 64


@pytest.mark.parametrize(
    ("monitored", "unmonitored", "paired"),
    [
        # same bytes in two folders (a run with --checkpoints copies): paired by the hash
        ({"model_key": "ckpt_v2/m.safetensors", "checkpoint_sha256": A},
         {"model_key": "shipped/m.safetensors", "checkpoint_sha256": A}, True),
        # same path, other bytes (the file was replaced between the runs): not the same policy
        ({"model_key": "m.safetensors", "checkpoint_sha256": A},
         {"model_key": "m.safetensors", "checkpoint_sha256": B}, False),
        # other path and other bytes
        ({"model_key": "x.safetensors", "checkpoint_sha256": A},
         {"model_key": "y.safetensors", "checkpoint_sha256": B}, False),
        # rows recorded before hashes were: the path decides
        ({"model_key": "m.safetensors"}, {"model_key": "m.safetensors"}, True),
        ({"model_key": "m.safetensors", "checkpoint_sha256": A}, {"model_key": "m.safetensors"}, True),
        ({"model_key": "m.safetensors"}, {"model_key": "m.safetensors", "checkpoint_sha256": A}, True),
        ({"model_key": "x.safetensors"}, {"model_key": "y.safetensors", "checkpoint_sha256": A}, False),
        # the expert has no checkpoint (hash None): the path key "expert" pairs
        ({"model_key": "expert", "checkpoint_sha256": None},
         {"model_key": "expert", "checkpoint_sha256": None}, True),
    ],
)  # fmt: skip
def test_rewind_stats_pair_by_checkpoint_bytes_else_by_path(
    monitored: dict, unmonitored: dict, paired: bool
) -> None:
    records = [
        _rec("spr", "drop", 0, True, rewinds=1, recovered=True, **monitored),
        _rec("spr+no-monitor", "drop", 0, False, **unmonitored),
    ]
    (stats,) = rewind_stats(records)
    assert stats["paired"] == int(paired)
    assert stats["rescued"] == (1 if paired else None)


def test_rewind_stats_prefer_the_pair_with_the_same_bytes() -> None:
    records = [
        _rec("spr", "drop", 0, True, rewinds=1, model_key="new/m.safetensors", checkpoint_sha256=A),
        _rec("spr+no-monitor", "drop", 0, True, model_key="new/m.safetensors", checkpoint_sha256=B),
        _rec("old+no-monitor", "drop", 0, False, model_key="old/m.safetensors", checkpoint_sha256=A),
    ]
    (stats,) = rewind_stats(records)
    assert (stats["paired"], stats["rescued"], stats["unneeded_trigger_episodes"]) == (1, 1, 0)
