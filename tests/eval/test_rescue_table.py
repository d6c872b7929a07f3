"""benchmarks/rescue_table.py: pairs each monitored row with its unmonitored one and counts rescues."""

from __future__ import annotations

import json
from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def table(benchmark_script):
    return benchmark_script("rescue_table")


def row(policy: str, episode: int, success: bool, rewind_steps: tuple[int, ...] = (), **fired: int) -> dict:
    return {
        "task": "libero_object/0",
        "suite": "faults",
        "policy": policy,
        "episode": episode,
        "status": "ok",
        "success": success,
        "rewinds": len(rewind_steps),
        "rewind_steps": list(rewind_steps),
        "fired": fired,
    }


# episodes 40-43 are drop, knock, push, block (the faults suite cycles by episode index)
ROWS = [
    row("base", 40, True),
    row("mon", 40, False, (200,), empty_grasp=1),  # lost, and a false rewind
    row("base", 41, False),
    row("mon", 41, True, (96,), empty_grasp=1),  # rescued by an early rewind
    row("base", 42, False),
    row("mon", 42, False, (300,)),  # rewound late, not rescued
    row("base", 43, True),
    row("mon", 43, True),  # kept, never rewound
    row("mon", 44, True),  # no pair: left out
]


def test_each_kind_of_episode_counts_rescued_lost_and_false_rewinds(table) -> None:
    tally, timing, fired = table.pair_tables(ROWS, "mon", "base", (136, 200))
    assert {k: tally[k]["n"] for k in tally} == {"drop": 1, "knock": 1, "push": 1, "block": 1, "all": 4}
    everything = tally["all"]
    assert (everything["base"], everything["monitored"], everything["rewound"]) == (2, 2, 3)
    assert (everything["rescued"], everything["lost"], everything["false"]) == (1, 1, 1)
    assert (tally["knock"]["rescued"], tally["drop"]["lost"], tally["block"]["false"]) == (1, 1, 0)
    assert dict(timing["<= 136"]) == {"n": 1, "rescued": 1}
    assert dict(timing["> 200"]) == {"n": 1, "rescued": 0}
    assert fired == {"empty_grasp": 1}


def test_the_script_prints_one_table_per_monitored_policy(table, tmp_path: Path, capsys) -> None:
    (tmp_path / "episodes.jsonl").write_text("\n".join(json.dumps(r) for r in ROWS) + "\n")
    assert table.main([str(tmp_path), "--baseline", "base"]) == 0
    out = capsys.readouterr().out
    assert "## mon against base" in out
    assert "| all | 4 | 2 | 2 | 3 | 1/2 | 1/2 | 1/2 |" in out


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json\n", "episodes.jsonl:1: not JSON"),
        ('{"status": "ok", "task": "t"}\n', "episodes.jsonl:1: a row without"),
    ],
)
def test_a_corrupt_file_is_named_with_its_line(
    table, tmp_path: Path, capsys, text: str, message: str
) -> None:
    (tmp_path / "episodes.jsonl").write_text(text)
    assert table.main([str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_without_baseline_rows_it_says_so(table, tmp_path: Path, capsys) -> None:
    (tmp_path / "episodes.jsonl").write_text(json.dumps(ROWS[1]) + "\n")
    assert table.main([str(tmp_path), "--baseline", "base"]) == 2
    assert "no base rows" in capsys.readouterr().err


def test_at_a_shorter_limit_late_successes_fail_and_late_rewinds_vanish(table) -> None:
    rows = [
        {**row("base", 40, True), "max_steps": 560, "success_step": 300},  # a success after step 280
        {**row("mon", 40, True, (96, 290)), "max_steps": 560, "success_step": 250},
        {**row("base", 41, False), "max_steps": 560, "success_step": None},
    ]
    cut = table.at_limit(rows, 280)
    assert [r["success"] for r in cut] == [False, True, False]
    assert (cut[1]["rewind_steps"], cut[1]["rewinds"], cut[1]["max_steps"]) == ([96], 1, 280)
    assert rows[1]["rewind_steps"] == [96, 290]  # the rows read are not changed
    tally, _, _ = table.pair_tables(cut, "mon", "base", (136, 200))
    assert (tally["all"]["rescued"], tally["all"]["base"]) == (1, 0)


def test_a_limit_past_the_recorded_one_is_refused(table) -> None:
    rows = [{**row("base", 40, True), "max_steps": 280, "success_step": 200, "job_id": "j"}]
    with pytest.raises(ValueError, match="row j stopped at 280 steps"):
        table.at_limit(rows, 560)
