"""Synthetic rollouts with known outcomes, for trying replay and calibration without a robot.

A successful episode works through its subtasks: the count falls from ``subtasks`` to 0, with an
occasional spurious reading one above the truth, and the planned trajectory moves towards the next
goal with a pixel of jitter, pausing now and then (the arm waiting for a grasp). A failed
episode either *drops* the object (the count goes back up for good) or gets *stuck* (the planned
trajectory freezes, up to a little jitter) and runs out of time. Opt-in, for the detectors beyond
the paper's: a *stall* failure (the count stays where it is while the trajectory keeps moving:
a grasp that failed and is retried forever), ``flicker`` (the count alternates between the old and
the new value for a few queries at a subtask boundary) and ``confidence`` (a count confidence that
drops after a failure). Every draw comes from the explicit ``random.Random`` or seed given; the
opt-in features draw nothing unless enabled, so the default episodes stay as they were.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

from progress_monitor._formatter import format_plan
from progress_monitor._plan import Plan, Point, Subtask
from progress_monitor.offline._schema import Episode, QueryRecord
from progress_monitor.offline._writer import RolloutLogWriter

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
    failures: tuple[str, ...] = ("drop", "stuck"),
    flicker: float = 0.0,
    confidence: bool = False,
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
        failures: the failure kinds drawn from (``drop``, ``stuck``, ``stall``).
        flicker: chance that a subtask boundary flickers (old and new count alternate 2-5 queries).
        confidence: give plans a count confidence (about 0.9, about 0.3 once a failure began).

    Example:
        >>> ep = synthetic_episode(random.Random(0), "ep0", success=True)
        >>> len(ep.queries), ep.success, ep.queries[-1].plan.count <= 1
        (40, True, True)
    """
    failure = None if success else rng.choice(failures)
    per_subtask = queries / (subtasks + 0.5)
    # A drop comes after the first subtask is done, so that the count visibly goes back up.
    fail_at = rng.randrange(int(per_subtask) + 1, max(int(per_subtask) + 2, queries * 3 // 4))
    if failure == "stuck":
        fail_at = rng.randrange(queries // 4, queries // 2)
    gripper = (128.0, 40.0)
    goals = [Point(rng.randrange(30, 226), rng.randrange(60, 226)) for _ in range(subtasks)]
    paused_for = 0
    flickers: dict[int, int] = {}
    if flicker > 0:
        for boundary in range(1, subtasks + 1):
            if rng.random() < flicker:
                flickers[round(boundary * per_subtask)] = rng.randint(2, 5)
    records = []
    for q in range(queries):
        done = min(subtasks, int(q / per_subtask))
        if failure == "drop" and q >= fail_at:
            done = 0 if q >= fail_at + 1 else min(done, subtasks - 1)
        if failure == "stall" and q >= fail_at:
            done = min(done, int(fail_at / per_subtask))
        for at, length in flickers.items():
            if at <= q < at + length and (q - at) % 2 == 1 and done > 0:
                done -= 1  # the old count once more
        count = subtasks - done
        if rng.random() < noise:
            count = min(subtasks, count + 1) if count < subtasks else count
        stuck = failure == "stuck" and q >= fail_at
        failing = failure is not None and q >= fail_at
        if paused_for == 0 and not stuck and rng.random() < pause:
            paused_for = rng.randrange(2, 7)
        if failing and failure == "stall":  # the arm retries around the same spot
            gripper = (gripper[0] + rng.randint(-6, 6), gripper[1] + rng.randint(-6, 6))
        elif not stuck and paused_for == 0:
            goal = goals[min(done, subtasks - 1)]
            gripper = (gripper[0] + (goal.x - gripper[0]) * 0.12, gripper[1] + (goal.y - gripper[1]) * 0.12)
        paused_for = max(0, paused_for - 1)
        goal = goals[min(done, subtasks - 1)]
        jitter = 1  # inference noise: a pixel either way
        start = Point(
            _clip(gripper[0] + rng.randint(-jitter, jitter)), _clip(gripper[1] + rng.randint(-jitter, jitter))
        )
        mid = Point(_clip((start.x + goal.x) / 2), _clip((start.y + goal.y) / 2))
        belief = None
        if confidence:
            belief = min(1.0, max(0.0, rng.gauss(0.3 if failing else 0.9, 0.08)))
        plan = Plan(
            count=count,
            subtasks=tuple(Subtask(None, g) for g in goals[subtasks - count :]) if count else (),
            trajectory=(start, mid, goal),
            count_confidence=belief,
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
    failures: tuple[str, ...] = ("drop", "stuck"),
    flicker: float = 0.0,
    confidence: bool = False,
    init_states: int | None = None,
) -> Iterator[Episode]:
    """``n`` synthetic episodes, lazily, from ``random.Random(seed)``; ids ``ep00000``, ``ep00001``...

    ``init_states``: record ``extra["init_state"] = i % init_states``, as ``spr eval`` logs do.
    The other options are :func:`synthetic_episode`'s.

    Example:
        >>> sum(not e.success for e in synthetic_episodes(100, seed=1))
        36
    """
    rng = random.Random(seed)
    for i in range(n):
        success = rng.random() >= failure_rate
        episode = synthetic_episode(
            rng,
            f"ep{i:05d}",
            success=success,
            queries=queries,
            noise=noise,
            pause=pause,
            failures=failures,
            flicker=flicker,
            confidence=confidence,
        )
        if init_states is not None:
            episode = replace(episode, extra={**episode.extra, "init_state": i % init_states})
        yield episode


def write_synthetic_log(
    path: str | Path, n: int, seed: int, *, failure_rate: float = 0.3, **options: Any
) -> Path:
    """Write ``n`` synthetic episodes to a rollout log at ``path`` (answers as SPR text; the plans,
    with their count confidence, too). ``options`` go to :func:`synthetic_episodes`."""
    with RolloutLogWriter(path, meta={"synthetic": True, "seed": seed}) as log:
        for episode in synthetic_episodes(n, seed, failure_rate=failure_rate, **options):
            task = episode.task or _TASK
            for record in episode.queries:
                answer = None if record.plan is None else format_plan(record.plan)
                log.write_query(
                    episode.episode_id,
                    task,
                    query=record.query,
                    env_step=record.env_step,
                    answer=answer,
                    plan=record.plan
                    if record.plan is not None and record.plan.count_confidence is not None
                    else None,
                )
            log.end_episode(
                episode.episode_id, success=episode.success, length=episode.length, **episode.extra
            )
    return Path(path)
