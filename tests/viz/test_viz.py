"""Annotated frames, the GIF and the rerun recording, from a hand-made episode (no simulator)."""

from __future__ import annotations

import re
import shutil
import stat
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from progress_monitor import REWIND_INSTRUCTION as REWIND
from progress_monitor import MonitorConfig, Plan, Point, ProgressMonitor, Subtask
from spr_reference.viz.annotate import COLORS, FrameInfo, annotate_frame, draw_disc, draw_polyline
from spr_reference.viz.timeline import (
    FAULT_BANNER_STEPS,
    FrameCapture,
    episode_events,
    episode_frames,
)

pytest.importorskip("PIL")


def _plan(count: int) -> Plan:
    subtasks = (Subtask("pick up the red cube", Point(128, 160)), Subtask("lift it up", Point(128, 120)))
    return Plan(count=count, subtasks=subtasks[-count:], trajectory=(Point(100, 40), Point(128, 160)))


def _episode() -> tuple[SimpleNamespace, FrameCapture]:
    """Counts 2,1,1,2,2 -> the paper preset rewinds at query 4 (3 rewind queries), then success."""
    monitor = ProgressMonitor(MonitorConfig.preset("paper"))
    monitor.reset("pick up the red cube")
    queries, instruction = [], "pick up the red cube"
    capture = FrameCapture()
    for i, count in enumerate([2, 1, 1, 2, 2, 2, 2, 2, 1]):
        plan = _plan(count)
        decision = monitor.step(plan)
        queries.append(
            SimpleNamespace(
                step=8 * i,
                instruction=instruction,
                answer=plan,
                plan=plan,
                decision=decision,
                true_grip_pixel=Point(100, 40),
            )
        )
        instruction = decision.instruction
        obs = SimpleNamespace(
            step=8 * i,
            image=np.full((64, 64, 3), 8 * i, np.uint8),
            grip_pixel=SimpleNamespace(grid=Point(100, 40)),
        )
        capture(None, obs, None)
    result = SimpleNamespace(queries=tuple(queries), faults=(("drop_object", 20),), success_step=70, steps=70)
    return result, capture


def test_draw_disc_and_polyline_colour_the_right_pixels() -> None:
    img = np.zeros((20, 20, 3), np.uint8)
    draw_disc(img, 10, 5, 2, (255, 0, 0))
    assert tuple(img[5, 10]) == (255, 0, 0)
    assert tuple(img[5, 13]) == (0, 0, 0)
    draw_disc(img, -5, -5, 2, (1, 1, 1))  # off-image: nothing, no error
    draw_polyline(img, [(0, 19), (19, 19)], (0, 255, 0), width=0.6)
    assert all(tuple(img[19, x]) == (0, 255, 0) for x in range(20))


GREY = (90, 90, 90)


def test_annotated_frames_have_a_fixed_size_and_show_the_plan() -> None:
    image = np.full((128, 128, 3), GREY[0], np.uint8)
    bare = annotate_frame(image, FrameInfo(step=0, instruction="x"))
    full = annotate_frame(
        image,
        FrameInfo(
            step=9,
            instruction="return to initial position",
            count=2,
            subtasks=((128, 128, "a"),),
            trajectory=((0, 0), (40, 20)),
            grip=(64, 200),
            status="rewind",
            events=("e1", "e2", "e3"),
            banner="fault: gripper forced open",
        ),
    )
    assert bare.shape == full.shape == (full.shape[0], 384, 3)
    # the subtask goal (image centre, 192, 192) is a hollow ring: what is under it stays visible
    assert tuple(full[192, 192]) == GREY and tuple(full[192, 196]) == COLORS["subtask"]
    # the grip site (96, 300) is a thin cross open at its centre
    assert tuple(full[300, 96]) == GREY and tuple(full[303, 99]) == COLORS["grip"]
    assert tuple(full[-1, -1]) == COLORS["rewind"]  # the status bar
    # the banner: a band across the top in the fault colour; none without a banner
    assert tuple(bare[2, 380]) == GREY and tuple(full[2, 380]) != GREY
    assert np.abs(full[2, 380].astype(int) - COLORS["fault"]).max() < 60


def test_timeline_pairs_frames_with_plans_and_events() -> None:
    result, capture = _episode()
    kinds = [e.kind for e in episode_events(result)]
    assert kinds.count("anomaly") == 1
    assert kinds.count("rewind_start") == kinds.count("rewind_end") == 1
    assert "fault" in kinds and kinds[-1] == "success"
    frames = episode_frames(result, capture)
    assert [info.step for _, info in frames] == sorted(capture.frames)
    statuses = [info.status for _, info in frames]
    assert "rewind" in statuses
    assert frames[0][1].count == 2 and frames[1][1].count == 1


def test_a_fault_is_marked_by_a_banner_for_a_few_steps() -> None:
    result, capture = _episode()  # the fault fires at step 20
    banners = {info.step: info.banner for _, info in episode_frames(result, capture)}
    shown = {step for step, banner in banners.items() if banner}
    assert shown == {s for s in banners if 20 <= s < 20 + FAULT_BANNER_STEPS} == {24, 32}
    assert banners[24] == "fault: gripper forced open, the object drops"


def test_each_event_names_the_query_in_force_and_the_rewind_ends_with_the_instruction() -> None:
    result, _ = _episode()
    events = [(e.kind, e.step, e.query) for e in episode_events(result)]
    assert events == [
        ("fault", 20, 2),  # between queries 2 (step 16) and 3 (step 24)
        ("anomaly", 32, 4),
        ("rewind_start", 32, 4),
        ("rewind_end", 64, 8),  # query 7's chunk still runs under the rewind instruction
        ("success", 70, 8),
    ]
    assert [q.instruction for q in result.queries[7:]] == [REWIND, "pick up the red cube"]
    # the frames agree with the event line: rewinding until the task instruction is back
    status = {info.step: (info.status, info.instruction) for _, info in episode_frames(result, _episode()[1])}
    assert status[56] == ("rewind", REWIND) and status[64] == ("normal", "pick up the red cube")


def test_the_episode_ending_during_the_last_rewind_chunk_says_so() -> None:
    result, _ = _episode()
    cut = SimpleNamespace(**{**result.__dict__, "queries": result.queries[:8], "success_step": None})
    (end,) = [e for e in episode_events(cut) if e.kind == "rewind_end"]
    assert (end.step, end.query, end.text) == (
        56,
        7,
        "step 56: last rewind query; the episode ended before the next",
    )


def test_gif_is_written_with_one_frame_per_capture(tmp_path: Path) -> None:
    imageio = pytest.importorskip("imageio.v2")
    from spr_reference.viz.video import save_video

    result, capture = _episode()
    path = save_video(result, capture, tmp_path / "ep.gif")
    frames = imageio.mimread(path)
    assert len(frames) == len(capture.frames)
    (tmp_path / "plain").write_bytes(b"")  # a file made the ordinary way: the permissions to match
    assert stat.S_IMODE(path.stat().st_mode) == stat.S_IMODE((tmp_path / "plain").stat().st_mode)
    with pytest.raises(
        ValueError, match=re.escape("video suffix must be .gif or .mp4, actual value: '.avi'")
    ):
        save_video(result, capture, tmp_path / "ep.avi")


def test_mp4_is_written_atomically_with_every_frame(tmp_path: Path) -> None:
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("imageio_ffmpeg")
    from spr_reference.viz.video import save_video

    result, capture = _episode()
    path = save_video(result, capture, tmp_path / "ep.mp4", fps=5)
    frames = imageio.mimread(path)
    assert len(frames) == len(capture.frames)
    h, w = frames[0].shape[:2]
    assert h % 16 == 0 and w % 16 == 0
    assert [p.name for p in tmp_path.iterdir()] == ["ep.mp4"]  # no temporary file left behind


def test_a_failed_video_write_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    imageio = pytest.importorskip("imageio.v2")
    from spr_reference.viz.video import save_video

    def broken(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(imageio, "mimsave", broken)
    result, capture = _episode()
    with pytest.raises(OSError, match="disk full"):
        save_video(result, capture, tmp_path / "ep.gif")
    assert list(tmp_path.iterdir()) == []


def test_rerun_recording_is_valid(tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    from spr_reference.viz.rerun_log import save_rerun

    result, capture = _episode()
    path = save_rerun(result, capture, tmp_path / "ep.rrd", title="test")
    assert path.read_bytes()[:4] == b"RRF2"
    cli = shutil.which("rerun") or str(Path(__import__("sys").executable).parent / "rerun")
    if not Path(cli).exists():
        pytest.skip("the rerun CLI is not on PATH")
    verify = subprocess.run([cli, "rrd", "verify", str(path)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    printed = subprocess.run([cli, "rrd", "print", str(path)], capture_output=True, text=True).stdout
    for entity in (
        "/camera/image/subtasks",
        "/camera/image/trajectory",
        "/plan/remaining",
        "/monitor/events",
    ):
        assert entity in printed


def _rrd_rows(path: Path, entity: str) -> list[tuple[int, int | None]]:
    """``(step, query)`` of every row logged to ``entity``, in the order logged."""
    chunk = pytest.importorskip("rerun.chunk")
    rows = []
    for ch in chunk.RrdReader(path).stream():
        if ch.entity_path == entity:
            batch = ch.to_record_batch()
            queries = batch.column("query").to_pylist() if "query" in batch.schema.names else None
            steps = batch.column("step").to_pylist()
            rows += list(zip(steps, queries or [None] * len(steps), strict=True))
    return sorted(rows, key=lambda r: (r[0], -1 if r[1] is None else r[1]))


def test_rerun_events_and_images_sit_on_the_query_in_force(tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    from spr_reference.viz.rerun_log import save_rerun

    result, capture = _episode()
    capture.frames[20] = capture.frames[16]  # a frame between queries 2 and 3
    capture.grips[20] = None
    path = save_rerun(result, capture, tmp_path / "ep.rrd", title="test")
    assert _rrd_rows(path, "/monitor/events") == [(0, 0), (20, 2), (32, 4), (32, 4), (64, 8), (70, 8)]
    assert _rrd_rows(path, "/camera/image") == [(8 * i, i) for i in range(3)] + [(20, 2)] + [
        (8 * i, i) for i in range(3, 9)
    ]
