"""Import time of the core: ``import progress_monitor`` in a fresh interpreter, against loading every name.

Each case runs in a fresh subprocess (so nothing is cached in ``sys.modules``; the ``.pyc`` files
are, as after any install) and times only its import statements, with ``time.perf_counter``
inside the child. The cases take turns, run after run, so that machine load touches them alike.

- ``import progress_monitor``: what a CLI or a worker process pays to start;
- ``every exported name``: the same, then every name of ``__all__`` resolved. That loads the
  modules the package imported eagerly before its exports became lazy (the pydantic config
  models, ``offline``, the adapters): today's cost of a bare import, as a baseline in the same run;
- ``parse_plan, Plan``: a process that only reads answers (no pydantic);
- ``ProgressMonitor``: a process that runs the monitor (pydantic and the config models).

With ``--against SRC`` (the ``src`` folder of another version, e.g. from
``git archive main src | tar -x -C /tmp/main``), ``import progress_monitor`` of that version runs
in the same turns, for a ratio against that code itself rather than the eager stand-in.

Run::

    python benchmarks/bench_import.py [--runs 15] [--against /tmp/main/src] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

CASES = {
    "import progress_monitor": "import progress_monitor",
    "every exported name (the eager import before)": (
        "import progress_monitor\nfor n in progress_monitor.__all__: getattr(progress_monitor, n)"
    ),
    "from progress_monitor import parse_plan, Plan": "from progress_monitor import parse_plan, Plan",
    "from progress_monitor import ProgressMonitor": "from progress_monitor import ProgressMonitor",
}
_CHILD = "import time\n_t = time.perf_counter()\n{code}\nprint(time.perf_counter() - _t)\n"


def _env(src: Path) -> dict[str, str]:
    """The environment of a child that imports the package from ``src``."""
    path = os.pathsep.join(filter(None, [str(src), os.environ.get("PYTHONPATH")]))
    return {**os.environ, "PYTHONPATH": path}


def time_in_child(code: str, env: dict[str, str]) -> float:
    """Seconds the import statements take in a fresh interpreter."""
    out = subprocess.run(
        [sys.executable, "-c", _CHILD.format(code=code)], capture_output=True, text=True, env=env, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def _paired(top: list[float], bottom: list[float]) -> float:
    """The median of the same-run ratios."""
    return statistics.median(t / b for t, b in zip(top, bottom, strict=True))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15, help="fresh interpreters per case (default 15)")
    parser.add_argument("--against", type=Path, metavar="SRC", help="another version's src folder")
    parser.add_argument("--json", type=Path, metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args(argv)
    here = _env(Path(__file__).resolve().parents[1] / "src")
    cases = {name: (code, here) for name, code in CASES.items()}
    if args.against is not None:
        cases[f"import progress_monitor from {args.against}"] = (
            "import progress_monitor",
            _env(args.against),
        )
    for code, env in cases.values():  # once untimed: writes any missing .pyc files
        time_in_child(code, env)
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.runs):
        for name, (code, env) in cases.items():
            times[name].append(time_in_child(code, env))
    bare = times["import progress_monitor"]
    results = {
        name: {
            "median_ms": 1e3 * statistics.median(v),
            "max_ms": 1e3 * max(v),
            "over_import": _paired(v, bare),
        }
        for name, v in times.items()
    }
    print(f"{args.runs} fresh interpreters per case, Python {sys.version.split()[0]}\n")
    print("| case | median ms | max ms | / import progress_monitor (same-run ratios) |")
    print("|---|---:|---:|---:|")
    for name, r in results.items():
        print(f"| {name} | {r['median_ms']:.1f} | {r['max_ms']:.1f} | {r['over_import']:.1f}x |")
    if args.json is not None:
        args.json.write_text(json.dumps({"runs": args.runs, "results": results}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
