"""Draft-and-verify decoding against the fast decoder, on consecutive closed-loop queries.

Run::

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_decoding.py --frames /tmp/libero_object_frames.npz

The shipped LIBERO-Object model (128 px, wrist camera) first plays short closed-loop episodes of
LIBERO-Object tasks (``--tasks``, ``--steps`` control steps each, the ``paper`` monitor), and the
observations, instructions and answer ids of every query are kept (in ``--frames``, read back
instead of playing when the file exists). Then every query is decoded again, 1 thread, by the
fast decoder (:func:`~spr_reference.model.decoding.decode_answer`, one network call per choice)
and by :func:`~spr_reference.model.drafting.draft_decode` with the previous answer of the same
episode as the draft (none at an episode's first query), for each ``--max-draft``, exact and
``exact=False`` (one product per weight for the whole block), alternately on the same query.
``--oracle 4,64`` adds the same with the query's own answer as the draft, action bins included
(every guess right: the most a draft could give).

Reported per decoder: network calls, guessed and kept draft tokens per answer, median CPU and wall
ms per answer and the ratio of median CPU times to the fast decoder's, and how many answers differ
from the fast decoder's (ids or count probability; in parentheses: ids). ``*_cpu_ms`` is process
CPU time: on a shared machine wall time also counts the waits for a core; the load average before
and after is reported.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from spr_reference.model.checkpoint import load_checkpoint
from spr_reference.model.decoding import decode_answer
from spr_reference.model.drafting import DraftStats, draft_decode, draft_guesses
from spr_reference.model.grammar import ACT, Grammar
from spr_reference.model.policy import SPRPolicy, pretrained_path


def record_queries(tasks: list[int], steps: int, path: Path) -> None:
    """Play the episodes and write every query's observation, instruction and answer to ``path``."""
    from spr_reference.eval.policies import resolve_policy
    from spr_reference.loop import run_episode
    from spr_reference.sim import EnvConfig, make_env

    policy = SPRPolicy.pretrained("libero_object")
    rows: dict[str, list[Any]] = {"image": [], "wrist": [], "instruction": [], "episode": [], "ids": []}
    episode = [0]

    def recording(observation: Any, instruction: str) -> Any:
        out = policy(observation, instruction)
        rows["image"].append(np.asarray(observation.image))
        rows["wrist"].append(np.asarray(observation.wrist_image))
        rows["instruction"].append(instruction)
        rows["episode"].append(episode[0])
        rows["ids"].append(out.ids)
        return out

    for index, task in enumerate(tasks):
        episode[0] = index
        env = make_env(f"libero_object/{task}", EnvConfig(image_size=128, wrist=True))
        monitor = resolve_policy("spr", f"libero_object/{task}").build_monitor("paper")
        result = run_episode(env, recording, monitor, max_steps=steps, init_state=0, render=True, seed=0)
        print(f"libero_object/{task}: {len(result.queries)} queries, rewinds {result.rewinds}", flush=True)
        env.close()
    width = max(len(ids) for ids in rows["ids"])
    ids = np.array([[*ids, *[-1] * (width - len(ids))] for ids in rows["ids"]])
    tmp = path.with_suffix(".tmp.npz")
    arrays = {
        k: np.stack(v) if k in ("image", "wrist") else np.array(v) for k, v in rows.items() if k != "ids"
    }
    np.savez_compressed(tmp, ids=ids, **arrays)
    os.replace(tmp, path)


def kernel_rows(net: torch.nn.Module) -> dict[str, float]:
    """Max |difference| of a row computed among ``n`` rows (or queries) and computed alone.

    On the LIBERO-Object model's own weights and shapes (``0.0``: the same bits).
    """
    import torch.nn.functional as F

    gen = torch.Generator().manual_seed(0)
    block = net.blocks[0]
    out: dict[str, float] = {}
    for name, layer in (
        ("qkv", block.qkv),
        ("out", block.out),
        ("mlp up", block.mlp[0]),
        ("mlp down", block.mlp[2]),
    ):
        x = torch.randn(8, layer.weight.shape[1], generator=gen)
        alone = torch.cat([torch.addmm(layer.bias, x[i : i + 1], layer.weight.t()) for i in range(8)])
        for n in (2, 8):
            rows = torch.addmm(layer.bias, x[:n], layer.weight.t())
            out[f"addmm {name}, {n} rows"] = float((rows - alone[:n]).abs().max())
    heads, d = net.config.heads, net.config.d_model
    q, k, v = (torch.randn(1, heads, 120, d // heads, generator=gen) for _ in range(3))
    attention = F.scaled_dot_product_attention
    one = torch.cat([attention(q[:, :, 112 + i : 113 + i], k[:, :, : 113 + i], v[:, :, : 113 + i])
                     for i in range(8)], dim=2)  # fmt: skip
    mask = torch.arange(120)[None, :] <= torch.arange(112, 120)[:, None]
    block_att = F.scaled_dot_product_attention(q[:, :, 112:], k, v, attn_mask=mask)
    out["attention, 8 causal queries"] = float((block_att - one).abs().max())
    x = torch.randn(8, d, generator=gen)
    ln = torch.cat([F.layer_norm(x[i : i + 1], (d,), block.ln1.weight, block.ln1.bias) for i in range(8)])
    out["layer_norm, 8 rows"] = float(
        (F.layer_norm(x, (d,), block.ln1.weight, block.ln1.bias) - ln).abs().max()
    )
    y = torch.randn(8, 4 * d, generator=gen)
    out["gelu, 8 rows"] = float((F.gelu(y) - torch.cat([F.gelu(y[i : i + 1]) for i in range(8)])).abs().max())
    return out


def hit_rates(grammar: Grammar, answers: list[list[int]], episodes: list[int]) -> dict[str, str]:
    """How often a guess is the answer's token, per kind of choice, over consecutive queries.

    ``previous answer``: the previous query's token at the same grammar position (slot and
    occurrence); for action bins also ``row before`` (the first row: the previous answer's last).
    """
    from spr_reference.model.drafting import _advance

    names = {2: "count", 3: "description word", 4: "goal x", 5: "goal y", 6: "first word or end",
             11: "trajectory y", 12: "trajectory x or end"}  # fmt: skip
    hits: dict[str, list[int]] = {}
    for i in range(1, len(answers)):
        if episodes[i] != episodes[i - 1]:
            continue
        guesses = draft_guesses(grammar, answers[i - 1])
        last = {slot: token for (slot, _), token in sorted(guesses.items())}
        state, seen = grammar.start(), dict[int, tuple[int, ...]]()
        for token in answers[i][1:]:
            if state.forced() is None:
                slot, taken = state.slot(), seen.get(state.slot(), ())
                kind = (
                    f"action dim {state.col}" if state.kind == ACT else names.get(state.kind, str(state.kind))
                )
                tally = hits.setdefault(kind, [0, 0, 0])
                tally[0] += 1
                tally[1] += guesses.get((slot, len(taken))) == token
                tally[2] += state.kind == ACT and (taken[-1] if taken else last.get(slot)) == token
            _advance(state, seen, token)
    return {
        kind: f"{n} choices, previous answer {a / n:.0%}"
        + (f", row before {b / n:.0%}" if "action" in kind else "")
        for kind, (n, a, b) in sorted(hits.items())
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=Path, default=None, help="queries file (played when missing)")
    parser.add_argument("--tasks", default="0,3", help="LIBERO-Object task indices to play")
    parser.add_argument("--steps", type=int, default=160, help="control steps per episode")
    parser.add_argument("--max-draft", default="1,2,4", help="guesses per call to try")
    parser.add_argument("--oracle", default="", help="also these max_draft with the answer itself as draft")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    parser.add_argument("--kernels", action="store_true", help="only compare kernels' rows, n against 1")
    parser.add_argument("--hits", action="store_true", help="only the guesses' hit rates on the queries")
    args = parser.parse_args()
    if args.kernels:
        torch.set_num_threads(args.threads)
        with torch.inference_mode():
            rows = kernel_rows(load_checkpoint(pretrained_path("libero_object")).net.eval())
        for name, gap in rows.items():
            print(f"| {name} | {gap:.3g} |")
        return
    if args.frames is None:
        parser.error("--frames is required (but for --kernels)")
    load_before = os.getloadavg()
    if not args.frames.exists():
        record_queries([int(t) for t in args.tasks.split(",")], args.steps, args.frames)
    torch.set_num_threads(args.threads)
    ckpt = load_checkpoint(pretrained_path("libero_object"))
    net, grammar = ckpt.net.eval(), Grammar(ckpt.tokenizer, ckpt.config.answer)
    data = np.load(args.frames)
    queries = []
    for i, episode in enumerate(data["episode"]):
        first = i == 0 or data["episode"][i - 1] != episode
        previous = [] if first else [int(t) for t in data["ids"][i - 1] if t >= 0]
        queries.append((torch.from_numpy(data["image"][i])[None], torch.from_numpy(data["wrist"][i])[None],
                        torch.tensor([ckpt.tokenizer.text_ids(str(data["instruction"][i]))]), previous,
                        [int(t) for t in data["ids"][i] if t >= 0]))  # fmt: skip
    if args.hits:
        answers = [[int(t) for t in row if t >= 0] for row in data["ids"]]
        for kind, rate in hit_rates(grammar, answers, data["episode"].tolist()).items():
            print(f"| {kind} | {rate} |")
        return
    modes = [(f"draft, max_draft {m}", m, True, False) for m in map(int, args.max_draft.split(","))]
    modes.append((f"draft inexact, max_draft {modes[0][1]}", modes[0][1], False, False))
    for m in map(int, args.oracle.split(",") if args.oracle else []):
        modes += [
            (f"oracle draft, max_draft {m}", m, True, True),
            (f"oracle inexact, max_draft {m}", m, False, True),
        ]
    cpu: dict[str, list[float]] = {"fast": [], **{name: [] for name, *_ in modes}}
    wall: dict[str, list[float]] = {name: [] for name in cpu}
    totals = {name: DraftStats() for name, *_ in modes}
    differ: dict[str, list[dict[str, Any]]] = {name: [] for name, *_ in modes}
    recorded_equal = 0
    for repeat in range(args.repeats):
        for index, (image, wrist, instr, previous, recorded) in enumerate(queries):
            c0, w0 = time.process_time(), time.perf_counter()
            fast = decode_answer(net, grammar, image, instr, wrist)
            cpu["fast"].append(time.process_time() - c0)
            wall["fast"].append(time.perf_counter() - w0)
            recorded_equal += repeat == 0 and fast.ids == recorded
            for name, max_draft, exact, oracle in modes:
                c0, w0 = time.process_time(), time.perf_counter()
                draft = recorded if oracle else previous
                got, stats = draft_decode(net, grammar, image, instr, wrist, draft=draft, max_draft=max_draft,
                                          exact=exact, actions_from_draft=oracle)  # fmt: skip
                cpu[name].append(time.process_time() - c0)
                wall[name].append(time.perf_counter() - w0)
                if repeat == 0:
                    total = totals[name]
                    for field in ("calls", "choices", "drafted", "accepted"):
                        setattr(total, field, getattr(total, field) + getattr(stats, field))
                    if got != fast:
                        at = next(
                            (j for j, (a, b) in enumerate(zip(got.ids, fast.ids, strict=False)) if a != b),
                            None,
                        )
                        tokens = sum(a != b for a, b in zip(got.ids, fast.ids, strict=False))
                        p, q = got.count_probability, fast.count_probability
                        gap = None if p is None or q is None else abs(p - q)
                        differ[name].append(
                            {"query": index, "first_differing_id": at, "ids_differing": tokens,
                             "count_probability_gap": gap}
                        )  # fmt: skip
    n = len(queries)
    fast_cpu = statistics.median(cpu["fast"])
    choices = totals[modes[0][0]].choices / n
    rows = [{"decoder": "fast (one call per choice)", "calls": choices, "drafted": 0.0, "accepted": 0.0,
             "cpu_ms": 1e3 * fast_cpu, "wall_ms": 1e3 * statistics.median(wall["fast"]),
             "cpu_ratio": 1.0, "answers_differing": 0, "ids_differing": 0}]  # fmt: skip
    for name, *_ in modes:
        total = totals[name]
        rows.append({"decoder": name, "calls": total.calls / n, "drafted": total.drafted / n,
                     "accepted": total.accepted / n, "cpu_ms": 1e3 * statistics.median(cpu[name]),
                     "wall_ms": 1e3 * statistics.median(wall[name]),
                     "cpu_ratio": statistics.median(cpu[name]) / fast_cpu,
                     "answers_differing": len(differ[name]),
                     "ids_differing": sum(d["ids_differing"] > 0 for d in differ[name])})  # fmt: skip
    result = {"queries": n, "episodes": len(set(data["episode"].tolist())), "repeats": args.repeats,
              "threads": args.threads, "fast_equals_recorded": recorded_equal, "rows": rows,
              "differing": differ, "load_before": load_before, "load_after": os.getloadavg()}  # fmt: skip
    print(
        "| decoder | calls / answer | guessed / answer | kept / answer | CPU ms | wall ms | CPU ratio "
        "| answers differing (ids differing) |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['decoder']} | {r['calls']:.1f} | {r['drafted']:.1f} | {r['accepted']:.1f} "
              f"| {r['cpu_ms']:.1f} | {r['wall_ms']:.1f} | {r['cpu_ratio']:.2f}x "
              f"| {r['answers_differing']} / {n} ({r['ids_differing']}) |")  # fmt: skip
    print(json.dumps({k: v for k, v in result.items() if k != "rows"}))
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
