"""Backends: argument checks, and a worker that dies turning its jobs into crashed records."""

from __future__ import annotations

import os
import re
from dataclasses import asdict

import pytest

from spr_reference.eval.backends import _process, run_jobs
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
