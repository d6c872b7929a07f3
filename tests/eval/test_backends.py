"""Backends: argument checks, and a worker that dies turning its jobs into crashed records."""

from __future__ import annotations

import os
import re
from collections import OrderedDict
from dataclasses import asdict, dataclass

import pytest
from hypothesis import given
from hypothesis import strategies as st

from spr_reference.eval.backends import _pick, _process, run_jobs
from spr_reference.eval.episode import EpisodeJob


def _job(episode: int) -> EpisodeJob:
    return EpisodeJob("lift", "nominal", "expert", episode, 0, 10, 64, None, "paper", "/tmp/unused")


def _die_on_one(job: EpisodeJob) -> dict:
    if job.episode == 1:
        os._exit(3)  # the worker process dies, as on a segfault
    return {"job_id": job.job_id, **asdict(job), "status": "ok"}


def test_a_dead_worker_gives_crashed_records_and_the_rest_still_run() -> None:
    jobs = [_job(i) for i in range(4)]
    records = list(_process(jobs, 1, _die_on_one))
    by_id = {r["job_id"]: r for r in records}
    assert sorted(by_id) == sorted(j.job_id for j in jobs)  # nothing lost
    assert by_id[jobs[1].job_id]["status"] == "crashed"
    assert "BrokenProcessPool" in by_id[jobs[1].job_id]["error"]
    assert by_id[jobs[0].job_id]["status"] == "ok"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"backend": "dask"}, "unknown backend 'dask'; valid backends: serial, process, ray"),
        ({"workers": 0}, "workers must be >= 1, actual value: 0"),
    ],
)
def test_bad_arguments_are_named(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        run_jobs([_job(0)], **kwargs)


@dataclass(frozen=True)
class _Cell:
    task: str
    episode: int


def _recent(*tasks: str) -> OrderedDict:
    return OrderedDict.fromkeys(tasks)


@pytest.mark.parametrize(
    ("pending", "recent", "index"),
    [
        # nothing cached: the first job
        ([_Cell("a", 0), _Cell("b", 0)], (), 0),
        # the worker's task comes first within this episode
        ([_Cell("a", 0), _Cell("b", 0), _Cell("c", 0)], ("c",), 2),
        # ... or in the next episode
        ([_Cell("a", 0), _Cell("b", 0), _Cell("c", 1)], ("c",), 2),
        # never two episodes ahead of the earliest pending job
        ([_Cell("a", 0), _Cell("b", 1), _Cell("c", 2)], ("c",), 0),
        # the earliest of several cached tasks
        ([_Cell("a", 0), _Cell("b", 0), _Cell("c", 0)], ("c", "b"), 1),
        # no cached task in the window: the first job
        ([_Cell("a", 3), _Cell("b", 3)], ("z",), 0),
    ],
)
def test_a_worker_picks_the_earliest_job_of_a_task_it_has_cached(
    pending: list[_Cell], recent: tuple[str, ...], index: int
) -> None:
    assert _pick(pending, _recent(*recent)) == index


def test_jobs_without_a_task_or_episode_go_in_order() -> None:
    assert _pick([3, 1, 2], _recent("a")) == 0


@given(
    cells=st.lists(st.tuples(st.sampled_from("abcdefghij"), st.integers(0, 5)), min_size=1, max_size=40),
    recent=st.lists(st.sampled_from("abcdefghij"), max_size=3),
)
def test_a_pick_stays_within_one_episode_of_the_earliest_pending_job(
    cells: list[tuple[str, int]], recent: list[str]
) -> None:
    pending = sorted((_Cell(t, e) for t, e in cells), key=lambda c: c.episode)  # episode-major, as planned
    job = pending[_pick(pending, _recent(*recent))]
    assert job.episode <= pending[0].episode + 1
    cached = [c for c in pending if c.task in recent and c.episode <= pending[0].episode + 1]
    assert job == (cached[0] if cached else pending[0])


def _echo(job: _Cell) -> dict:
    return {"job_id": f"{job.task}{job.episode}", "status": "ok"}


def test_two_workers_run_every_job_once() -> None:
    jobs = [_Cell(t, e) for e in range(4) for t in "abcd"]  # episode-major, as plan_jobs orders them
    records = list(_process(jobs, 2, _echo))
    assert sorted(r["job_id"] for r in records) == sorted(f"{j.task}{j.episode}" for j in jobs)
