"""Synthetic rollouts with known outcomes, for trying replay and calibration without a robot.

A successful episode works through its subtasks: the count falls from ``subtasks`` to 0, with an
occasional spurious reading one above the truth, and the planned trajectory moves towards the next
goal with a pixel of jitter, pausing now and then (the arm waiting for a grasp). A failed
episode either *drops* the object (the count goes back up for good) or gets *stuck* (the planned
trajectory freezes, up to a little jitter) and runs out of time. Every draw comes from the
explicit ``random.Random`` or seed given.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from pathlib import Path

from progress_monitor.formatter import format_plan
from progress_monitor.offline.logs import Episode, QueryRecord
from progress_monitor.offline.writer import RolloutLogWriter
from progress_monitor.plan import Plan, Point, Subtask

__all__ = ["synthetic_episode", "synthetic_episodes", "write_synthetic_log"]

_TASK = "put the bowl on the plate"


def _clip(v: float) -> int:
    return max(0, min(255, round(v)))


def synthetic_episode(
    rng: random.Random,
    episode_id: str,
    *,
    success: bool,
    queries: int = 40,
    subtasks: int = 2,
    noise: float = 0.04,
    pause: float = 0.08,
) -> Episode:
    """One synthetic episode (its answers are plans; no text).

    Args:
        rng: the source of randomness.
        episode_id: the id.
        success: whether the episode succeeds (fails by a drop or by getting stuck otherwise).
        queries: model queries in the episode.
        subtasks: subtasks at the start.
        noise: chance of a spurious count reading (one above the truth) at each query.
        pause: chance of starting a pause (trajectory unchanged, 2-6 queries) at each query.

    Example:
        >>> ep = synthetic_episode(random.Random(0), "ep0", success=True)
        >>> len(ep.queries), ep.success, ep.queries[-1].plan.count <= 1
        (40, True, True)
    """
    failure = None if success else rng.choice(("drop", "stuck"))
    per_subtask = queries / (subtasks + 0.5)
    # A drop comes after the first subtask is done, so that the count visibly goes back up.
    fail_at = rng.randrange(int(per_subtask) + 1, max(int(per_subtask) + 2, queries * 3 // 4))
    if failure == "stuck":
        fail_at = rng.randrange(queries // 4, queries // 2)
    gripper = (128.0, 40.0)
    goals = [Point(rng.randrange(30, 226), rng.randrange(60, 226)) for _ in range(subtasks)]
    paused_for = 0
    records = []
    for q in range(queries):
        done = min(subtasks, int(q / per_subtask))
        if failure == "drop" and q >= fail_at:
            done = 0 if q >= fail_at + 1 else min(done, subtasks - 1)
        count = subtasks - done
        if rng.random() < noise:
            count = min(subtasks, count + 1) if count < subtasks else count
        stuck = failure == "stuck" and q >= fail_at
        if paused_for == 0 and not stuck and rng.random() < pause:
            paused_for = rng.randrange(2, 7)
        if not stuck and paused_for == 0:
            goal = goals[min(done, subtasks - 1)]
            gripper = (gripper[0] + (goal.x - gripper[0]) * 0.12, gripper[1] + (goal.y - gripper[1]) * 0.12)
        paused_for = max(0, paused_for - 1)
        goal = goals[min(done, subtasks - 1)]
        jitter = 1  # inference noise: a pixel either way
        start = Point(
            _clip(gripper[0] + rng.randint(-jitter, jitter)), _clip(gripper[1] + rng.randint(-jitter, jitter))
        )
        mid = Point(_clip((start.x + goal.x) / 2), _clip((start.y + goal.y) / 2))
        plan = Plan(
            count=count,
            subtasks=tuple(Subtask(None, g) for g in goals[subtasks - count :]) if count else (),
            trajectory=(start, mid, goal),
        )
        records.append(QueryRecord(q, q * 8, _TASK, None, plan, None, False))
    extra = {} if failure is None else {"failure": failure, "fail_at": fail_at}
    return Episode(episode_id, "<synthetic>", "rollout", _TASK, success, queries * 8, tuple(records), extra)


def synthetic_episodes(
    n: int,
    seed: int,
    *,
    failure_rate: float = 0.3,
    queries: int = 40,
    noise: float = 0.04,
    pause: float = 0.08,
) -> Iterator[Episode]:
    """``n`` synthetic episodes, lazily, from ``random.Random(seed)``; ids ``ep00000``, ``ep00001``...

    Example:
        >>> sum(not e.success for e in synthetic_episodes(100, seed=1))
        36
    """
    rng = random.Random(seed)
    for i in range(n):
        success = rng.random() >= failure_rate
        yield synthetic_episode(rng, f"ep{i:05d}", success=success, queries=queries, noise=noise, pause=pause)


def write_synthetic_log(path: str | Path, n: int, seed: int, *, failure_rate: float = 0.3) -> Path:
    """Write ``n`` synthetic episodes to a rollout log at ``path`` (answers as SPR text)."""
    with RolloutLogWriter(path, meta={"synthetic": True, "seed": seed}) as log:
        for episode in synthetic_episodes(n, seed, failure_rate=failure_rate):
            task = episode.task or _TASK
            for record in episode.queries:
                answer = None if record.plan is None else format_plan(record.plan)
                log.write_query(
                    episode.episode_id, task, query=record.query, env_step=record.env_step, answer=answer
                )
            log.end_episode(
                episode.episode_id, success=episode.success, length=episode.length, **episode.extra
            )
    return Path(path)
