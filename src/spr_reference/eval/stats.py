"""Statistics over episode records: success with Wilson intervals, drops from nominal, rewind stats.

Definitions (also in ``docs/results.md``):

- **success rate**: successes / finished episodes of a (task, suite, policy) cell; crashed
  episodes are counted apart (``crashed``) and excluded from the rate. 95% Wilson score interval.
- **drop from nominal**: ``nominal rate - suite rate`` in percentage points, per policy, over the
  tasks both suites ran (averaged over tasks as in the seed's tables).
- **success vs max episode length** ``L``: an episode counts as a success at ``L`` when it succeeded
  at or before step ``L``. Episodes stop at the first success and a shorter limit only truncates
  the same rollout, so this equals rerunning with limit ``L`` (for every ``L`` up to the run's).
- **rewind statistics** (monitored policies): triggers per episode; *episodes recovered after a
  rewind* (success after the first rewind); *unneeded triggers*: a monitored episode with at
  least one trigger whose **paired** episode (same task, suite, episode index, so the same
  initial state, perturbation and fault seed, and the same underlying policy without the monitor)
  succeeded; *rescued*: a monitored episode with a trigger that succeeded while its pair failed.
  Pairs need the unmonitored policy in the run (e.g. ``spr`` with ``no-rewind`` when no
  dedicated no-rewind checkpoint exists, or ``baseline`` with ``baseline+reverse-replay``).
  "The same underlying policy" is the same checkpoint bytes (``checkpoint_sha256``) when both
  rows record them, so copies of a checkpoint in another folder (``--checkpoints``) still pair
  and two different files at one path never do; otherwise the same checkpoint path (``model_key``).

Example:
    >>> lo, hi = wilson_interval(45, 50)
    >>> round(lo, 3), round(hi, 3)
    (0.786, 0.957)
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from typing import Any

__all__ = [
    "length_limits",
    "rewind_stats",
    "success_curve",
    "success_table",
    "suite_drops",
    "suites",
    "summarize",
    "wilson_interval",
]


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (``(0, 1)`` when ``n == 0``)."""
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, actual values: successes={successes}, n={n}")
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def _ok(records: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in records if r.get("status") == "ok"]


def success_table(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (task, suite, policy): n, successes, rate, Wilson CI, crashed, mean steps."""
    cells: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in records:
        cells[(r["task"], r["suite"], r["policy"])].append(r)
    rows = []
    for (task, suite, policy), rs in sorted(cells.items()):
        ok = _ok(rs)
        wins = sum(bool(r["success"]) for r in ok)
        lo, hi = wilson_interval(wins, len(ok))
        steps = [r["success_step"] for r in ok if r["success"]]
        rows.append(
            {
                "task": task,
                "suite": suite,
                "policy": policy,
                "resolved": next((r.get("resolved") for r in rs if r.get("resolved")), None),
                "n": len(ok),
                "successes": wins,
                "rate": wins / len(ok) if ok else None,
                "ci_low": lo if ok else None,
                "ci_high": hi if ok else None,
                "crashed": len(rs) - len(ok),
                "mean_success_step": sum(steps) / len(steps) if steps else None,
            }
        )
    return rows


def suite_drops(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (suite, policy): mean rate over tasks, and the drop from nominal on the same tasks (points)."""
    by: dict[tuple[str, str], dict[str, float]] = defaultdict(dict)
    for row in rows:
        if row["rate"] is not None:
            by[(row["suite"], row["policy"])][row["task"]] = row["rate"]
    out = []
    for (suite, policy), rates in sorted(by.items()):
        nominal = by.get(("nominal", policy), {})
        shared = sorted(set(rates) & set(nominal))
        mean = sum(rates.values()) / len(rates)
        drop = (
            100 * (sum(nominal[t] for t in shared) - sum(rates[t] for t in shared)) / len(shared)
            if shared and suite != "nominal"
            else None
        )
        out.append(
            {"suite": suite, "policy": policy, "tasks": len(rates), "mean_rate": mean, "drop_pts": drop}
        )
    return out


def success_curve(
    records: Sequence[dict[str, Any]], limits: Sequence[int], *, suite: str | None = None
) -> dict[str, list[float]]:
    """Per policy: the success rate (over its finished episodes) at each max episode length.

    ``suite`` keeps only that suite's episodes; ``None`` pools all suites.
    """
    by: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in _ok(records):
        if suite is None or r["suite"] == suite:
            by[r["policy"]].append(r)
    return {
        policy: [
            sum(1 for r in rs if r["success"] and r["success_step"] <= limit) / len(rs) for limit in limits
        ]
        for policy, rs in sorted(by.items())
    }


class _Pairs:
    """The unmonitored episodes, found by episode and by checkpoint bytes, else checkpoint path."""

    def __init__(self, records: Iterable[dict[str, Any]]) -> None:
        self.by_sha: dict[tuple[Any, ...], dict[str, Any]] = {}
        self.by_path: dict[tuple[Any, ...], dict[str, Any]] = {}
        for r in records:
            if r.get("checkpoint_sha256"):
                self.by_sha.setdefault((*self._episode(r), r["checkpoint_sha256"]), r)
            self.by_path.setdefault((*self._episode(r), r["model_key"]), r)

    @staticmethod
    def _episode(r: dict[str, Any]) -> tuple[Any, ...]:
        return r["task"], r["suite"], r["episode"]

    def of(self, r: dict[str, Any]) -> dict[str, Any] | None:
        """The unmonitored pair of monitored episode ``r``, or ``None``."""
        sha = r.get("checkpoint_sha256")
        if sha and (pair := self.by_sha.get((*self._episode(r), sha))) is not None:
            return pair
        pair = self.by_path.get((*self._episode(r), r["model_key"]))
        if pair is not None and sha and pair.get("checkpoint_sha256"):
            return None  # the same path held other bytes: not the same policy
        return pair


def rewind_stats(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (suite, monitored policy): triggers per episode, recovered, unneeded, rescued (see module)."""
    ok = _ok(records)
    unmonitored = _Pairs(r for r in ok if not r.get("monitored"))
    cells: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in ok:
        if r.get("monitored"):
            cells[(r["suite"], r["policy"])].append(r)
    out = []
    for (suite, policy), rs in sorted(cells.items()):
        triggered = [r for r in rs if r["rewinds"] > 0]
        pairs = [(r, unmonitored.of(r)) for r in rs]
        paired = [(r, p) for r, p in pairs if p is not None]
        paired_triggered = [(r, p) for r, p in paired if r["rewinds"] > 0]
        out.append(
            {
                "suite": suite,
                "policy": policy,
                "episodes": len(rs),
                "triggers": sum(r["rewinds"] for r in rs),
                "triggers_per_episode": sum(r["rewinds"] for r in rs) / len(rs),
                "episodes_with_trigger": len(triggered),
                "recovered_after_rewind": sum(bool(r.get("recovered")) for r in triggered),
                "paired": len(paired),
                "unneeded_trigger_episodes": sum(bool(p["success"]) for _, p in paired_triggered)
                if paired
                else None,
                "rescued": sum(bool(r["success"]) and not p["success"] for r, p in paired_triggered)
                if paired
                else None,
                "lost": sum(not r["success"] and bool(p["success"]) for r, p in paired_triggered)
                if paired
                else None,
            }
        )
    return out


def suites(records: Sequence[dict[str, Any]]) -> list[str]:
    """The suites of the finished episodes, nominal first, then in name order."""
    names = {r["suite"] for r in _ok(records)}
    return sorted(names, key=lambda name: (name != "nominal", name))


def length_limits(records: Sequence[dict[str, Any]]) -> list[int]:
    """The max episode lengths the success curve is read at: 20 steps up to the longest limit run."""
    top = max((r["max_steps"] for r in _ok(records)), default=0)
    return sorted({max(1, round(top * f / 20)) for f in range(1, 21)}) if top else []


def summarize(records: Sequence[dict[str, Any]], *, command: str | None = None) -> dict[str, Any]:
    """Every statistic of a run, computed once (``results.json``; the report renders it).

    Keys: ``command``, ``success`` (:func:`success_table`), ``drops`` (:func:`suite_drops`),
    ``rewinds`` (:func:`rewind_stats`), ``success_vs_length`` (``limits``, pooled ``rates``,
    ``by_suite``: :func:`success_curve`), ``crashed`` (``job_id``, ``error``).
    """
    rows = success_table(records)
    limits = length_limits(records)
    return {
        "command": command,
        "success": rows,
        "drops": suite_drops(rows),
        "rewinds": rewind_stats(records),
        "success_vs_length": {
            "limits": limits,
            "rates": success_curve(records, limits),
            "by_suite": {suite: success_curve(records, limits, suite=suite) for suite in suites(records)},
        },
        "crashed": [
            {"job_id": r["job_id"], "error": r.get("error")} for r in records if r.get("status") != "ok"
        ],
    }
