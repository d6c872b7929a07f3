"""Curation throughput and memory on the datasets people already have (LIBERO's release, the
no-noops regeneration, LeRobot v2.1 / v3.0 with AV1 video), on fixtures the harness writes in
those formats, and on 500-demo inputs synthesized by repeating a demo.

Steps (each a subcommand):

    python benchmarks/bench_sources.py make DIR                # sim: the harness-made fixtures
    python benchmarks/bench_sources.py repeat DIR BIG --demos 500
    python benchmarks/bench_sources.py measure DIR BIG --demos 50 500 [--json out.json]

``measure`` runs every case in a fresh child process (``child``) and prints a markdown table:
frames read per second (video decoding included; the one-off camera build is timed apart), the
resident set before curating (after the scene build: robosuite, LIBERO and MuJoCo loaded), its
peak while curating (``VmRSS`` sampled every 20 ms) and the process's ``ru_maxrss``. ``stream``
cases load, curate and format every record of every demo without writing; ``records`` and
``sprvla`` cases are the ``spr curate`` command itself (``--format``), writing to a folder
deleted afterwards.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # tests.curation: the public-format writers

SOURCES = {
    "libero": "libero_spatial",
    "no-noops": "libero_spatial_no_noops",
    "lerobot-v2.1": "lerobot_v21",
    "lerobot-v3.0": "lerobot_v30",
}


def make(args: argparse.Namespace) -> None:
    from tests.curation.libero_fixtures import make_datasets

    out = Path(args.dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    made = make_datasets(out)
    print(
        f"made {sorted(k for k in made if isinstance(made[k], Path))} in {time.perf_counter() - start:.0f} s"
    )


def _repeat_hdf5(src: Path, dst: Path, demos: int) -> None:
    """Every demo group hard-linked to the file's last demo: ``demos`` demos, one copy of the data."""
    import h5py

    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(src, dst)
    with h5py.File(dst, "a") as fh:
        data = fh["data"]
        keys = sorted(data, key=lambda k: int(k.split("_")[1]))
        last = keys[-1]
        for key in keys[:-1]:
            del data[key]
        for i in range(demos):
            if f"demo_{i}" != last:
                data[f"demo_{i}"] = data[last]


def _renumbered(rows: Any, episode: int) -> Any:
    import pyarrow as pa

    column = rows.schema.get_field_index("episode_index")
    return rows.set_column(column, "episode_index", pa.array([episode] * rows.num_rows, pa.int64()))


def _repeat_lerobot(src: Path, dst: Path, demos: int, version: str) -> None:
    """``demos`` episodes that all show the source's last episode (its video linked, not copied)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    info = json.loads((src / "meta/info.json").read_text())
    shutil.rmtree(dst, ignore_errors=True)
    (dst / "meta").mkdir(parents=True)
    if version == "v2.1":
        episodes = [json.loads(line) for line in (src / "meta/episodes.jsonl").read_text().splitlines()]
        last = episodes[-1]
        rows = pq.read_table(src / f"data/chunk-000/episode_{last['episode_index']:06d}.parquet")
        videos = [k for k, f in info["features"].items() if f["dtype"] == "video"]
        for i in range(demos):
            path = dst / f"data/chunk-{i // 1000:03d}/episode_{i:06d}.parquet"
            path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(_renumbered(rows, i), path)
            for key in videos:
                video = dst / f"videos/chunk-{i // 1000:03d}/{key}/episode_{i:06d}.mp4"
                video.parent.mkdir(parents=True, exist_ok=True)
                os.link(src / f"videos/chunk-000/{key}/episode_{last['episode_index']:06d}.mp4", video)
        lines = [json.dumps({**last, "episode_index": i}) + "\n" for i in range(demos)]
        (dst / "meta/episodes.jsonl").write_text("".join(lines))
        shutil.copy(src / "meta/tasks.jsonl", dst / "meta/tasks.jsonl")
        n = rows.num_rows
    else:
        data = pq.read_table(src / "data/chunk-000/file-000.parquet")
        meta = pq.read_table(src / "meta/episodes/chunk-000/file-000.parquet").to_pylist()[-1]
        rows = data.filter(pc.equal(data["episode_index"], meta["episode_index"]))
        n = rows.num_rows
        path = dst / "data/chunk-000/file-000.parquet"
        path.parent.mkdir(parents=True)
        pq.write_table(pa.concat_tables([_renumbered(rows, i) for i in range(demos)]), path)
        for video in (src / "videos").rglob("*.mp4"):
            target = dst / video.relative_to(src)
            target.parent.mkdir(parents=True, exist_ok=True)
            os.link(video, target)
        metas = [
            {**meta, "episode_index": i, "dataset_from_index": i * n, "dataset_to_index": (i + 1) * n}
            for i in range(demos)
        ]
        (dst / "meta/episodes/chunk-000").mkdir(parents=True)
        pq.write_table(pa.Table.from_pylist(metas), dst / "meta/episodes/chunk-000/file-000.parquet")
        shutil.copy(src / "meta/tasks.parquet", dst / "meta/tasks.parquet")
    info["total_episodes"] = demos
    info["total_frames"] = demos * n
    (dst / "meta/info.json").write_text(json.dumps(info, indent=4))


def repeat(args: argparse.Namespace) -> None:
    src, big = Path(args.dir), Path(args.big)
    for demos in args.demos:
        for kind, folder in SOURCES.items():
            target = big / str(demos) / folder
            if kind in ("libero", "no-noops"):
                (file,) = (src / folder).glob("*.hdf5")
                _repeat_hdf5(file, target / file.name, demos)
            else:
                _repeat_lerobot(src / folder, target, demos, kind.split("-")[1])
        print(f"{big / str(demos)}: {demos} demos per source")


class RssSampler:
    """The process's resident set (``VmRSS``) sampled every 20 ms; ``peak`` in MB since ``start``."""

    def __init__(self) -> None:
        import threading

        self.peak = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @staticmethod
    def now() -> float:
        with open("/proc/self/status") as fh:
            line = next(line for line in fh if line.startswith("VmRSS:"))
        return int(line.split()[1]) / 1024

    def _run(self) -> None:
        while not self._stop.wait(0.02):
            self.peak = max(self.peak, self.now())

    def start(self) -> RssSampler:
        self.peak = self.now()
        self._thread.start()
        return self

    def stop(self) -> float:
        self._stop.set()
        self._thread.join()
        return max(self.peak, self.now())


def child(args: argparse.Namespace) -> None:
    """One measurement; prints a JSON line."""
    from spr_reference.curation import CurationError, CurationPipeline
    from spr_reference.curation.sources import LazyEpisodes, open_source
    from spr_reference.curation.sources.scene import scene_camera_model

    start = time.perf_counter()
    scene_camera_model("libero_spatial/0")  # the one-off scene build, timed apart
    camera = time.perf_counter() - start
    rss_before = RssSampler.now()
    kind = "lerobot" if args.kind.startswith("lerobot") else args.kind
    source = open_source(args.path, kind)
    frames = records = output = 0
    sampler = RssSampler().start()
    t0 = time.perf_counter()
    if args.mode == "stream":
        pipeline = CurationPipeline()
        for episode in LazyEpisodes(source):
            frames += episode.length
            try:
                records += len(pipeline.curate(episode).records())
            except CurationError:  # the fixture's demo cut short (spr curate --skip-bad-demos)
                continue
    else:
        from spr_reference.cli import main

        out = Path(tempfile.mkdtemp(prefix="bench-sources-"))
        try:
            command = [
                "curate",
                str(args.path),
                str(out / "o"),
                "--quiet",
                "--skip-bad-demos",
                "--source",
                kind,
                "--format",
                args.mode,
            ]
            status = main(command + (["--no-wrist"] if args.no_wrist else []))
            if status != 0:
                raise SystemExit(f"spr curate failed: {status}")
            frames = sum(len(source.actions(r)) for r in source.demos())
            output = sum(f.stat().st_size for f in (out / "o").rglob("*") if f.is_file())
        finally:
            shutil.rmtree(out, ignore_errors=True)
    seconds = time.perf_counter() - t0
    rss_peak = sampler.stop()
    print(
        json.dumps(
            {
                "kind": args.kind,
                "mode": args.mode + (" (no wrist)" if args.no_wrist else ""),
                "output_mb": output / 2**20,
                "demos": len(source.demos()),
                "frames": frames,
                "seconds": seconds,
                "frames_per_s": frames / seconds,
                "camera_build_s": camera,
                "rss_before_mb": rss_before,
                "rss_peak_curation_mb": rss_peak,
                "maxrss_process_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            }
        )
    )


def measure(args: argparse.Namespace) -> None:
    rows = []
    for demos in args.demos:
        for kind, folder in SOURCES.items():
            if kind not in args.kinds:
                continue
            for mode in args.modes:
                base = Path(args.big) / str(demos) if demos else Path(args.dir)
                path = base / folder
                command = [sys.executable, __file__, "child", kind, str(path), "--mode", mode]
                command += ["--no-wrist"] if args.no_wrist else []
                done = subprocess.run(command, capture_output=True, text=True, check=False)
                if done.returncode:
                    print(done.stderr[-2000:], file=sys.stderr)
                    raise SystemExit(f"{kind} {mode} {demos}: failed")
                rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
                print(rows[-1], file=sys.stderr)
    header = ("source", "mode", "demos", "frames", "frames/s", "output (MB)", "camera build (s)")
    print("| " + " | ".join((*header, "RSS before (MB)", "peak RSS curating (MB)", "ru_maxrss (MB)")) + " |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['kind']} | {r['mode']} | {r['demos']} | {r['frames']} | {r['frames_per_s']:.0f} | "
            f"{r['output_mb']:.0f} | {r['camera_build_s']:.1f} | {r['rss_before_mb']:.0f} | "
            f"{r['rss_peak_curation_mb']:.0f} | {r['maxrss_process_mb']:.0f} |"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    commands = parser.add_subparsers(dest="command", required=True)
    p = commands.add_parser("make")
    p.add_argument("dir")
    p = commands.add_parser("repeat")
    p.add_argument("dir")
    p.add_argument("big")
    p.add_argument("--demos", type=int, nargs="+", default=[500])
    p = commands.add_parser("measure")
    p.add_argument("dir")
    p.add_argument("big")
    p.add_argument("--demos", type=int, nargs="+", default=[0, 500], help="0: the fixtures themselves")
    p.add_argument(
        "--modes", nargs="+", default=["stream", "records"], choices=["stream", "records", "sprvla"]
    )
    p.add_argument("--kinds", nargs="+", default=sorted(SOURCES), choices=sorted(SOURCES))
    p.add_argument("--no-wrist", action="store_true")
    p.add_argument("--json", default=None)
    p = commands.add_parser("child")
    p.add_argument("kind", choices=sorted(SOURCES))
    p.add_argument("path")
    p.add_argument("--mode", default="stream", choices=["stream", "records", "sprvla"])
    p.add_argument("--no-wrist", action="store_true")
    args = parser.parse_args()
    {"make": make, "repeat": repeat, "measure": measure, "child": child}[args.command](args)


if __name__ == "__main__":
    main()
