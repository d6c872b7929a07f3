"""Fuzz and corruption run: the core's "a bad answer never raises" and every reader's clear failure.

Tries, with a fixed seed:

- the parser on generated answers (formatted plans cut and spliced, fragment soups, every
  ``str.isspace()`` character, random Unicode), strict and lenient, with a format round trip;
- the monitor on random episodes per preset and rewind mode, each saved and restored through JSON
  at random steps and compared with an uninterrupted run;
- corrupted rollout logs (ours and SPR's), read by ``iter_episodes`` and ``progress-monitor replay``;
- corrupted demo files and checkpoints (``benchmarks/fuzz_files.py``; they need h5py and torch).

Usage::

    python benchmarks/fuzz.py [--parser 100000] [--episodes 1000] [--logs 300] [--demos 200]
                              [--checkpoints 100] [--seed 0] [--json OUT]

Prints one row per target: inputs tried, how they ended, and failures (a failure is an exception
of the wrong type, a hang, a wrong result, a mismatch after a state round trip, or a file worker
whose peak memory passed 1 GiB). Exits 1 if any.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import random
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

from progress_monitor import (
    MonitorConfig,
    Plan,
    PlanParseError,
    Point,
    ProgressMonitor,
    Subtask,
    description_problem,
    format_plan,
)
from progress_monitor import parse_plan as parse
from progress_monitor.cli import main as cli
from progress_monitor.offline import RolloutLogWriter, iter_episodes, replay

WHITESPACE = [c for c in map(chr, range(sys.maxunicode + 1)) if c.isspace()]
FRAGMENTS = [
    "The depth map of the first image is ", "<DEPTH_START>", "<DEPTH_0>", "<DEPTH_127>", "<DEPTH_128>",
    "<depth_3>", "<DEPTH_END>", "The number of subtasks is ", "the number of remaining subtasks is ",
    "2", "-1", "65", "9" * 30, "9" * 5000, ".", ". ", ", ", " and ", "; ", " at ", "The subtask goals are: ",
    "The positions of subtask goals are ", "pick up the bowl", "place it, then.", "[", "]", "[1, 2]",
    "[[1, 2], [3, 4]]", "[256, 0]", "[[", "]]", "The trajectory of the end effector in the first image is ",
    "The trajectory of the end effector is ", "the action that the robot should take is ",
    "[[0.1, -0.2, 1e-5]]", "nan", "inf", "1e999", "'ä'", '"x"', "ÄĢ", "'", "[[1,\x1c2]]", "\x00", "\ud800",
    "[" * 1500,
    *WHITESPACE,
]  # fmt: skip
WORDS = [
    "pick",
    "up",
    "the",
    "bowl",
    "at",
    "and",
    "plate,",
    "cup.",
    "[x]",
    "(left)",
    "1.5",
    "é",
    "日本",
    "🙂",
]
PARSE_FIELDS = {"text", "depth", "count", "subtasks", "trajectory", "actions"}


def random_plan(rng: random.Random) -> Plan:
    """A valid plan with random fields (descriptions that are hard to split included)."""

    def point() -> Point:
        return Point(rng.randrange(256), rng.randrange(256))

    def maybe(value: Any) -> Any:
        return value if rng.random() < 0.7 else None

    def description() -> str:
        text = " ".join(rng.choices(WORDS, k=rng.randint(1, 6)))
        return text if description_problem(text) is None else "pick up the bowl"

    width = rng.randint(0, 8)
    described = rng.random() < 0.7  # all subtasks described, or none
    subtasks = tuple(Subtask(description() if described else None, point()) for _ in range(rng.randint(0, 4)))
    return Plan(
        count=maybe(rng.randint(0, 64)),
        subtasks=maybe(subtasks),
        trajectory=maybe(tuple(point() for _ in range(rng.randint(0, 5)))),
        depth=maybe(tuple(rng.randrange(128) for _ in range(rng.choice((0, 4, 100))))),
        actions=maybe(
            tuple(tuple(rng.uniform(-2, 2) for _ in range(width)) for _ in range(rng.randint(0, 4)))
        ),
    )


def random_text(rng: random.Random) -> str:
    """An answer near a valid one, a fragment soup, whitespace runs or random Unicode."""
    kind = rng.random()
    if kind < 0.5:
        text = format_plan(random_plan(rng)) or "The number of subtasks is 1."
        for _ in range(rng.randint(0, 4)):
            cut = rng.randint(0, len(text))
            end = min(len(text), cut + rng.randint(0, 20))
            text = text[:cut] + rng.choice(FRAGMENTS) + text[end:]
        if rng.random() < 0.3:  # every space of the answer replaced by other whitespace
            text = "".join(rng.choice(WHITESPACE) if c == " " else c for c in text)
        return text
    if kind < 0.85:
        return "".join(rng.choices(FRAGMENTS, k=rng.randint(0, 40)))
    return "".join(chr(rng.randrange(0x20000)) for _ in range(rng.randint(0, 40)))


def _timed(text: str) -> float:
    start = time.perf_counter()
    with contextlib.suppress(PlanParseError):
        parse(text)
    parse(text, strict=False)
    return time.perf_counter() - start


def fuzz_parser(n: int, rng: random.Random) -> dict[str, Any]:
    outcome: Counter[str] = Counter()
    failures: list[str] = []
    slowest, slowest_text = 0.0, ""
    for _ in range(n):
        text = random_text(rng)
        start = time.perf_counter()
        try:
            strict: Plan | None = parse(text)
        except PlanParseError as err:
            strict = None
            if err.field not in PARSE_FIELDS or not 0 <= err.position <= len(text):
                failures.append(f"bad PlanParseError {err.field!r} at {err.position}: {text!r:.80}")
        except Exception as err:
            strict = None
            failures.append(f"strict raised {type(err).__name__}: {err}: {text!r:.80}")
        try:
            lenient = parse(text, strict=False)
        except Exception as err:
            failures.append(f"lenient raised {type(err).__name__}: {err}: {text!r:.80}")
            continue
        if time.perf_counter() - start > slowest:  # a candidate: re-timed, best of 3 (load is noise)
            took = min(_timed(text) for _ in range(3))
            if took > slowest:
                slowest, slowest_text = took, text
        if strict is not None:
            outcome["read"] += 1
            if lenient != strict or lenient.problems:
                failures.append(f"lenient differs from strict: {text!r:.80}")
            elif strict.present and parse(format_plan(strict)) != strict:
                failures.append(f"format round trip differs: {text!r:.80}")
        else:
            outcome["refused" if lenient.problems else "silent"] += 1
            if not lenient.problems:
                failures.append(f"strict refused but lenient reports no problem: {text!r:.80}")
    return {
        "tried": n,
        "outcomes": dict(outcome),
        "failures": failures,
        "slowest_call_ms": 1000 * slowest,
        "slowest_text": f"{len(slowest_text)} characters: {slowest_text!r:.120}",
    }


def random_answer(rng: random.Random, count: int, trajectory: tuple[Point, ...]) -> Any:
    kind = rng.random()
    if kind < 0.1:
        return None
    if kind < 0.3:
        return random_text(rng)
    width = rng.choice((7, 7, 7, 2, 0, 8))
    actions = tuple(tuple(rng.uniform(-1, 1) for _ in range(width)) for _ in range(rng.randint(0, 3)))
    plan = Plan(count=count, trajectory=trajectory, actions=actions if rng.random() < 0.8 else None)
    return format_plan(plan) if kind < 0.5 else plan


def random_executed(rng: random.Random) -> Any:
    kind = rng.random()
    if kind < 0.8:
        return None
    if kind < 0.9:
        return [[rng.uniform(-1, 1) for _ in range(7)] for _ in range(rng.randint(0, 4))]
    return rng.choice([[[math.nan] * 7], [[1.0, 2.0]], [["x"] * 7], 5, "text", [[]]])


def fuzz_monitor(n: int, rng: random.Random) -> dict[str, Any]:
    rows = {}
    for preset in ("paper", "sprvla"):
        for mode in ("instruction", "reverse_replay"):
            base = MonitorConfig.preset(preset)
            config = base.model_copy(update={"rewind": base.rewind.model_copy(update={"mode": mode})})
            stats: Counter[str] = Counter()
            failures: list[str] = []
            for episode in range(n):
                try:
                    _episode(config, rng, stats)
                except Exception as err:
                    failures.append(f"episode {episode}: {type(err).__name__}: {err}")
            rows[f"{preset}/{mode}"] = {"tried": n, "outcomes": dict(stats), "failures": failures}
    return rows


def _episode(config: MonitorConfig, rng: random.Random, stats: Counter[str]) -> None:
    straight, resumed = ProgressMonitor(config), ProgressMonitor(config)
    straight.reset("put the bowl on the plate")
    resumed.reset("put the bowl on the plate")
    count, trajectory = rng.randint(0, 5), (Point(10, 10),)
    for step in range(rng.randint(1, 60)):
        count = max(0, min(64, count + rng.choice((-1, 0, 0, 1, 1))))
        if rng.random() < 0.3:
            trajectory = (Point(rng.randrange(256), rng.randrange(256)),)
        answer, executed = random_answer(rng, count, trajectory), random_executed(rng)
        expected = straight.step(answer, executed_actions=executed)
        if rng.random() < 0.2:
            fresh = ProgressMonitor(config)
            fresh.load_state_dict(json.loads(json.dumps(resumed.state_dict())))
            resumed = fresh
            stats["round trips"] += 1
        got = resumed.step(answer, executed_actions=executed)
        if got != expected:
            raise AssertionError(f"step {step}: restored {got} != uninterrupted {expected}")
        if expected.step != step or (expected.instruction == config.rewind.instruction) != expected.rewinding:
            raise AssertionError(f"step {step}: inconsistent decision {expected}")
        stats["steps"] += 1
        stats["rewinds"] += expected.rewind_started
        stats["problems reported"] += expected.parse_error is not None


LINE_CORRUPTIONS = [
    b"[" * 100_000,
    b'{"type": "query", "episode": "ep0", "query": ' + b"9" * 5000 + b"}",
    b'{"type": "query", "episode": "ep0", "query": 1, "answer": "\xff\xfe"}',
    b'{"type": "query", "episode": "ep0", "query": 1, "answer": "[[1,\\u001c2]]"}',
    b'{"type": "query", "episode": 7, "query": "1"}',
    b'{"type": "query", "episode": "ep0", "query": -3, "plan": {"count": 999}}',
    b'{"type": "episode"}',
    b'{"type": "header", "format": "progress-monitor/rollout", "version": 2}',
    b'{"type": "query", "episode": "ep0", "query": 1, "decision": [1]}',
    b"[1, 2, 3]",
    b"null",
    b'{"type": "query", "epis',
    b"\x00\x01\x02 binary",
]


def _good_log(path: Path, rng: random.Random, episodes: int) -> None:
    with RolloutLogWriter(path, meta={"seed": 0}) as log:
        for e in range(episodes):
            count = 3
            for q in range(rng.randint(1, 12)):
                count = max(0, count + rng.choice((-1, 0, 1)))
                answer = format_plan(Plan(count=count, trajectory=(Point(5, 5),)))
                log.write_query(f"ep{e}", "task", query=q, env_step=8 * q, answer=answer)
            log.end_episode(f"ep{e}", success=rng.random() < 0.5, length=100)


def fuzz_logs(n: int, rng: random.Random) -> dict[str, Any]:
    outcome: Counter[str] = Counter()
    failures: list[str] = []
    configs = {"paper": MonitorConfig.preset("paper"), "sprvla": MonitorConfig.preset("sprvla")}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(n):
            path = Path(tmp) / f"log{i}.jsonl"
            _good_log(path, rng, rng.randint(1, 4))
            lines = path.read_bytes().splitlines()
            for _ in range(rng.randint(1, 3)):
                at = rng.randrange(len(lines))
                if rng.random() < 0.7:
                    lines[at] = rng.choice(LINE_CORRUPTIONS)
                else:
                    lines[at] = lines[at][: rng.randrange(len(lines[at]) + 1)]
            if rng.random() < 0.1:
                lines = [rng.choice([b"# not a log", b'[{"timestep": "x"}', b'{"frames": 3}'])]
            path.write_bytes(b"\n".join(lines) + b"\n")
            try:
                errors: list[Exception] = []
                episodes = list(iter_episodes([path], on_error=errors.append))
                list(replay(episodes, configs))
                code = cli(["replay", str(path), "--quiet"], stdout=io.StringIO(), stderr=io.StringIO())
                if code not in (0, 1):
                    failures.append(f"log {i}: replay exit code {code}")
                outcome["read, bad records skipped" if errors else "read"] += 1
                outcome["bad records"] += len(errors)
            except Exception as err:
                failures.append(f"log {i}: {type(err).__name__}: {err}")
    return {"tried": n, "outcomes": dict(outcome), "failures": failures}


def _row(name: str, result: dict[str, Any]) -> str:
    outcomes = ", ".join(f"{k} {v:,}" for k, v in sorted(result["outcomes"].items()))
    return f"| {name} | {result['tried']:,} | {outcomes} | {len(result['failures'])} |"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--parser", type=int, default=100_000, help="generated answers (default 100000)")
    p.add_argument("--episodes", type=int, default=1000, help="episodes per preset and mode (default 1000)")
    p.add_argument("--logs", type=int, default=300, help="corrupted rollout logs (default 300)")
    p.add_argument("--demos", type=int, default=200, help="corrupted demo files (default 200; needs h5py)")
    p.add_argument(
        "--checkpoints", type=int, default=100, help="corrupted checkpoints (default 100; needs torch)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, help="also write the results (failures included) as JSON")
    args = p.parse_args(argv)
    results: dict[str, Any] = {}
    started = time.perf_counter()
    results["parser"] = fuzz_parser(args.parser, random.Random(args.seed))
    for name, row in fuzz_monitor(args.episodes, random.Random(args.seed + 1)).items():
        results[f"monitor {name}"] = row
    results["rollout logs"] = fuzz_logs(args.logs, random.Random(args.seed + 2))
    if args.demos or args.checkpoints:
        import fuzz_files

        results.update(fuzz_files.fuzz(args.demos, args.checkpoints, args.seed + 3))
    elapsed = time.perf_counter() - started
    print(f"fuzz run, seed {args.seed}, {elapsed:.0f} s (python {sys.version.split()[0]})\n")
    print("| target | tried | outcomes | failures |\n|---|---|---|---|")
    for name, result in results.items():
        print(_row(name, result))
    parser = results["parser"]
    slowest = f"{parser['slowest_call_ms']:.2f} ms (best of 3), {parser['slowest_text']}"
    print(f"\nslowest answer to parse (strict + lenient): {slowest}")
    for name in ("demo files", "checkpoints"):
        if name in results:
            print(f"peak memory of the {name} worker: {results[name]['peak_worker_rss_mib']:.0f} MiB")
    for name, result in results.items():
        for failure in result["failures"][:5]:
            print(f"FAILED {name}: {failure}")
    if args.json is not None:
        args.json.write_text(
            json.dumps({"seed": args.seed, "seconds": elapsed, "results": results}, indent=1)
        )
    return 1 if any(r["failures"] for r in results.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
