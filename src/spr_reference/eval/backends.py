"""Execution backends for evaluation jobs: in-process, a local process pool, or Ray.

Each yields one record per job as jobs finish, in any order. The process pool uses the ``spawn``
start method (a fresh interpreter per worker, so no MuJoCo/EGL state is inherited) and sets
:data:`WORKER_ENV` in each worker before anything imports robosuite; every worker keeps its own
simulators and policies cached across jobs, and each job goes to a worker that has its task's
simulator cached where one does (:func:`_pick`), so workers rarely rebuild a scene. A worker
that dies (segfault, out of memory) turns its in-flight jobs into ``crashed`` records; a new
worker takes its place for the rest. Workers die with
their parent: killing ``spr eval`` (even with ``kill -9``) stops them, so no orphan keeps running
queued episodes into ``--out`` (Linux: ``PR_SET_PDEATHSIG``; elsewhere a thread that watches the
parent). The multiprocessing resource tracker exits once the parent and the workers are gone.

Ray (``--backend ray``) needs the ``ray`` extra: ``pip install -e ".[ray]"`` from a clone. It runs
``run_job`` as remote tasks (``ray.init(address=...)`` to join a cluster; local otherwise).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from typing import Any, Final

from progress_monitor import install_hint
from spr_reference.eval.episode import _MAX_ENVS, EpisodeJob, run_job

__all__ = ["BACKENDS", "WORKER_ENV", "run_jobs"]

BACKENDS: Final = ("serial", "process", "ray")
_NEEDS_RAY: Final = f"the ray backend needs ray: {install_hint('ray')}  (or pip install 'ray>=2.9')"


_PR_SET_PDEATHSIG: Final = 1  # linux/prctl.h


def die_with_parent(parent: int) -> None:
    """Make this process exit when process ``parent`` (the one that started it) dies.

    On Linux the kernel sends ``SIGKILL`` when the parent dies (``prctl(PR_SET_PDEATHSIG)``: call it
    in a process started from the parent's main thread); elsewhere a daemon thread polls the parent.
    """
    armed = False
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)
    if not armed:

        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, name="parent-watch", daemon=True).start()


WORKER_ENV: Final = {"MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
"""Set in every worker unless already set: EGL rendering, one OpenMP thread (the policy runs one
torch thread). llvmpipe's rasteriser threads (``LP_NUM_THREADS``) are left at Mesa's default:
the measurements in ``docs/performance.md`` did not show a setting that pays."""


def _worker_init(parent: int) -> None:
    die_with_parent(parent)
    for name, value in WORKER_ENV.items():
        os.environ.setdefault(name, value)


def _crashed(job: EpisodeJob, error: str) -> dict[str, Any]:
    from dataclasses import asdict

    return {"job_id": job.job_id, **asdict(job), "status": "crashed", "error": error, "wall_time": None}


def _serial(jobs: Sequence[EpisodeJob]) -> Iterator[dict[str, Any]]:
    for job in jobs:
        yield run_job(job)


def _affinity(job: Any) -> Any:
    """What a worker caches for ``job`` (its simulator: the task), or ``None`` for plain jobs."""
    return getattr(job, "task", None)


def _pick(pending: list[Any], recent: OrderedDict[Any, None]) -> int:
    """The index of the next job for a worker that last ran the tasks in ``recent``.

    The earliest pending job of a task in ``recent`` (its simulator is cached there), looking no
    further than the episode after the earliest pending one (jobs come episode-major, so an
    interrupted run still leaves every cell within one episode of the others); else the first.
    """
    first = getattr(pending[0], "episode", None)
    if first is None or not recent:
        return 0
    for index, job in enumerate(pending):
        if getattr(job, "episode", first) > first + 1:
            break
        if _affinity(job) in recent:
            return index
    return 0


class _Worker:
    """One worker process (a pool of one) and the tasks it ran last, newest last (its env cache)."""

    def __init__(self) -> None:
        self.pool: ProcessPoolExecutor | None = None
        self.futures: dict[Future[dict[str, Any]], Any] = {}
        self.recent: OrderedDict[Any, None] = OrderedDict()

    def submit(self, fn: Callable[[Any], dict[str, Any]], job: Any) -> None:
        if self.pool is None:
            self.pool = ProcessPoolExecutor(
                1, mp_context=get_context("spawn"), initializer=_worker_init, initargs=(os.getpid(),)
            )
        key = _affinity(job)
        if key is not None:
            self.recent[key] = None
            self.recent.move_to_end(key)
            while len(self.recent) > _MAX_ENVS:
                self.recent.popitem(last=False)
        self.futures[self.pool.submit(fn, job)] = job

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
        self.pool = None
        self.recent.clear()


def _process(
    jobs: Sequence[Any], workers: int, fn: Callable[[Any], dict[str, Any]] = run_job
) -> Iterator[dict[str, Any]]:
    pending = list(jobs)
    pool = [_Worker() for _ in range(workers)]
    try:
        while pending or any(w.futures for w in pool):
            for worker in pool:
                while pending and len(worker.futures) < 2:
                    worker.submit(fn, pending.pop(_pick(pending, worker.recent)))
            done, _ = wait([f for w in pool for f in w.futures], return_when=FIRST_COMPLETED)
            for worker in pool:
                broken = False
                for future in [f for f in worker.futures if f in done]:
                    job = worker.futures.pop(future)
                    try:
                        yield future.result()
                    except BrokenProcessPool:
                        broken = True
                        yield _crashed(job, "BrokenProcessPool: the worker process died during the episode")
                    except Exception as err:
                        yield _crashed(job, f"{type(err).__name__}: {err}")
                if broken:  # that worker is gone: record its queued job, start a new one for the rest
                    for job in worker.futures.values():
                        yield _crashed(
                            job, "BrokenProcessPool: a worker process died while this job was queued"
                        )
                    worker.futures.clear()
                    worker.close()
    finally:
        for worker in pool:
            worker.close()


def _ray(jobs: Sequence[EpisodeJob], workers: int, address: str | None) -> Iterator[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        raise ImportError(_NEEDS_RAY) from None
    if not ray.is_initialized():
        if address:
            ray.init(address=address, runtime_env={"env_vars": dict(WORKER_ENV)})
        else:
            ray.init(num_cpus=workers, include_dashboard=False, runtime_env={"env_vars": dict(WORKER_ENV)})
    remote = ray.remote(num_cpus=1, max_retries=0)(run_job)
    refs = {remote.remote(job): job for job in jobs}
    while refs:
        done, _ = ray.wait(list(refs), num_returns=1)
        for ref in done:
            job = refs.pop(ref)
            try:
                yield ray.get(ref)
            except Exception as err:
                yield _crashed(job, f"{type(err).__name__}: {err}")


def run_jobs(
    jobs: Sequence[EpisodeJob], *, backend: str = "process", workers: int = 2, ray_address: str | None = None
) -> Iterator[dict[str, Any]]:
    """Run ``jobs`` and yield one record per job as each finishes.

    Args:
        jobs: the episodes to run.
        backend: ``"process"`` (default), ``"serial"`` (this process) or ``"ray"``.
        workers: worker processes (process pool) or CPUs (local Ray).
        ray_address: a Ray cluster address (default: start Ray locally).

    Raises:
        ValueError: unknown backend or ``workers < 1``.
        ImportError: ``backend="ray"`` without ray installed (the message gives the install command).
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; valid backends: {', '.join(BACKENDS)}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, actual value: {workers}")
    if backend == "serial" or not jobs:
        return _serial(jobs)
    if backend == "process":
        return _process(jobs, workers)
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise ImportError(_NEEDS_RAY)
    return _ray(jobs, workers, ray_address)
