"""Figures of the reference SPR model: per-query latency, training throughput, checkpoint size.

Run::

    .venv/bin/python benchmarks/bench_model.py            # defaults: 128 px, chunk 8, 2 threads
    .venv/bin/python benchmarks/bench_model.py --threads 1 --queries 30

Latency is measured for a *full* answer of the default spec (count 2, two described subtasks,
a 5-point trajectory, an 8 x 7 action chunk: the decoder follows that answer, doing exactly the
network calls greedy decoding does) and for the answer an untrained network writes. The network
weights are random: the time does not depend on their values, only on the answer's length.
``reference_full_answer_*`` is the same answer from the decoder as it was before its fast path
(:mod:`spr_reference.model.decoding_reference`), run alternately with the fast one in the same
loop; ``full_answer_speedup`` is the ratio of their median CPU times.
``*_cpu_ms`` is process CPU time: on a shared machine wall time also counts the waits for a core.
The load average at the start is reported, since other jobs change the wall times a lot.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from progress_monitor import Plan, Point, Subtask
from spr_reference.model.checkpoint import save_checkpoint
from spr_reference.model.config import ModelConfig, TrainConfig
from spr_reference.model.data import ActionStats, synthetic_samples
from spr_reference.model.decoding import greedy_decode
from spr_reference.model.decoding_reference import reference_decode_answer
from spr_reference.model.grammar import Grammar
from spr_reference.model.network import SPRNet
from spr_reference.model.policy import SPRPolicy
from spr_reference.model.tokenizer import SPRTokenizer
from spr_reference.model.train import _loss, encode_samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--queries", type=int, default=20)
    parser.add_argument("--train-steps", type=int, default=8)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--image-size", type=int, default=128)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    config = ModelConfig(image_size=args.image_size)
    samples = synthetic_samples(256, image_size=args.image_size, chunk=config.answer.chunk, rng=rng)
    texts = [s.instruction for s in samples] + [t.description for s in samples for t in s.plan.subtasks]
    tok = SPRTokenizer.build([*texts, "pick up the red cube", "lift it above the table"])
    stats = ActionStats.fit(np.concatenate([s.actions for s in samples]))
    with torch.random.fork_rng():
        torch.manual_seed(0)
        net = SPRNet(config, tok.vocab_size)
    grammar = Grammar(tok, config.answer)
    report: dict[str, object] = {
        "load_average_1min": os.getloadavg()[0],"threads": args.threads, "image_size": args.image_size,
                                 "parameters": net.num_parameters()}  # fmt: skip

    with tempfile.TemporaryDirectory() as tmp:
        path = save_checkpoint(Path(tmp) / "model.safetensors", net, tok, stats)
        report["checkpoint_bytes"] = path.stat().st_size
        policy = SPRPolicy.from_checkpoint(path, threads=args.threads)
    full = Plan(count=2, subtasks=(Subtask("pick up the red cube", Point(100, 140)),
                                   Subtask("lift it above the table", Point(100, 80))),
                trajectory=tuple(Point(60 + 10 * i, 100 + 8 * i) for i in range(5)))  # fmt: skip
    target = tok.encode_plan(full, stats.to_bins(samples[0].actions))
    image = torch.from_numpy(samples[0].image)[None]
    instr = torch.tensor([tok.text_ids("lift the red cube")])
    timings: dict[str, list[float]] = {
        "full_answer_ms": [],
        "full_answer_cpu_ms": [],
        "reference_full_answer_ms": [],
        "reference_full_answer_cpu_ms": [],
        "untrained_answer_ms": [],
        "policy_call_ms": [],
    }
    lengths = {}
    for _ in range(args.queries):
        t0, c0 = time.perf_counter(), time.process_time()
        old = reference_decode_answer(policy.net, grammar, image, instr, follow=target).ids
        timings["reference_full_answer_cpu_ms"].append(1e3 * (time.process_time() - c0))
        timings["reference_full_answer_ms"].append(1e3 * (time.perf_counter() - t0))
        t0, c0 = time.perf_counter(), time.process_time()
        ids = greedy_decode(policy.net, grammar, image, instr, follow=target)
        t1 = time.perf_counter()
        timings["full_answer_cpu_ms"].append(1e3 * (time.process_time() - c0))
        free = greedy_decode(policy.net, grammar, image, instr)
        t2 = time.perf_counter()
        policy(samples[0].image, "lift the red cube")
        t3 = time.perf_counter()
        timings["full_answer_ms"].append(1e3 * (t1 - t0))
        timings["untrained_answer_ms"].append(1e3 * (t2 - t1))
        timings["policy_call_ms"].append(1e3 * (t3 - t2))
        lengths = {"full_answer_tokens": len(ids), "untrained_answer_tokens": len(free)}
    assert ids == target == old
    for name, values in timings.items():
        report[name] = {
            "median": round(statistics.median(values), 2),
            "p90": round(sorted(values)[int(0.9 * len(values))], 2),
        }
    report.update(lengths)
    report["full_answer_speedup"] = round(
        statistics.median(timings["reference_full_answer_cpu_ms"])
        / statistics.median(timings["full_answer_cpu_ms"]),
        2,
    )
    report["network_calls_full_answer"] = sum(grammar.walk(target)[1])

    data = encode_samples(samples, tok, grammar, stats, "full")
    net.train()
    optimizer = torch.optim.AdamW(net.parameters(), lr=1e-3)
    order = torch.randperm(len(data), generator=torch.Generator().manual_seed(0)).tolist()
    times = []
    for step in range(args.train_steps + 2):
        index = [order[(step * args.batch_size + i) % len(order)] for i in range(args.batch_size)]
        t0 = time.perf_counter()
        loss, _ = _loss(net, data.batch(index, config.max_instruction_tokens))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        times.append(time.perf_counter() - t0)
    steady = times[2:]  # the first steps warm up the allocator
    report["train_samples_per_s"] = round(args.batch_size / statistics.median(steady), 1)
    report["train_batch_size"] = args.batch_size
    report["default_train_config"] = TrainConfig().model_dump(include={"steps", "batch_size", "lr"})
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
