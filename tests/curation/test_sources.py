"""Dataset sources without a simulator: LIBERO HDF5, no-noops, LeRobot v2.1/v3.0 (real AV1 mp4),
orientations, detection, streaming and resume."""

from __future__ import annotations

import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from progress_monitor import parse_plan
from spr_reference.curation import CurationPipeline, RecordDataset, write_records
from spr_reference.curation.sources import (
    LazyEpisodes,
    LeRobotSource,
    LiberoHdf5Source,
    NoNoopsSource,
    SourceError,
    detect_source,
    open_source,
    pixels_in_orientation,
    to_policy_frames,
)

from .dataset_writers import write_lerobot_v21, write_lerobot_v30, write_libero_hdf5, write_nonoops_hdf5
from .synthetic_sources import (
    BDDL,
    BDDL_CONTENT,
    INSTRUCTION,
    NAME,
    STRUCTURE,
    TASK,
    FakeScenes,
    lerobot_episode,
    synthetic_libero_demo,
)


def _libero(path: Path, kinds: tuple[str, ...] = ("plain", "drop")) -> list:
    demos = [synthetic_libero_demo(i, kind) for i, kind in enumerate(kinds)]
    write_libero_hdf5(
        path,
        demos,
        instruction=INSTRUCTION,
        bddl_file_name=BDDL,
        bddl_content=BDDL_CONTENT,
        problem_name="libero_tabletop_manipulation",
    )
    return demos


def _marker_at(frame: np.ndarray, col: float, row: float) -> bool:
    return bool(frame[int(row), int(col)].min() == 255)


# -- orientations -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("orientation", "expected"),
    [
        ("rot180", [[0, 1, 2], [3, 4, 5]]),
        ("opengl", [[5, 4, 3], [2, 1, 0]]),  # stored turned: rows and columns flip back
        ("upright", [[2, 1, 0], [5, 4, 3]]),  # the true view: the harness mirrors the columns
    ],
)
def test_to_policy_frames_table(orientation: str, expected: list[list[int]]) -> None:
    frames = np.arange(6, dtype=np.uint8).reshape(1, 2, 3, 1)
    assert to_policy_frames(frames, orientation)[0, ..., 0].tolist() == expected


def test_unknown_orientation_is_named() -> None:
    with pytest.raises(
        ValueError,
        match=re.escape(
            "orientation must be one of ['opengl', 'rot180', 'upright'], actual value: 'flipped'"
        ),
    ):
        to_policy_frames(np.zeros((1, 2, 2, 3), np.uint8), "flipped")


@settings(max_examples=60, deadline=None)
@given(st.data(), st.integers(1, 40), st.integers(1, 40), st.sampled_from(["opengl", "rot180", "upright"]))
def test_a_policy_pixel_maps_onto_the_same_pixel_of_the_stored_frame(
    data: st.DataObject, width: int, height: int, orientation: str
) -> None:
    col = data.draw(st.integers(0, width - 1))
    row = data.draw(st.integers(0, height - 1))
    policy = np.zeros((1, height, width, 3), np.uint8)
    policy[0, row, col] = 255
    stored = {"rot180": policy, "opengl": policy[:, ::-1, ::-1], "upright": policy[:, :, ::-1]}[orientation]
    np.testing.assert_array_equal(to_policy_frames(stored, orientation), policy)
    ((c, r),) = pixels_in_orientation(np.array([[col + 0.5, row + 0.5]]), orientation, width, height)
    assert stored[0, int(r), int(c)].max() == 255  # the pixel centre lands on the same pixel


# -- LIBERO's released HDF5 -----------------------------------------------------------------


def test_libero_demos_align_each_frame_with_the_next_action(tmp_path: Path) -> None:
    raw = _libero(tmp_path / f"{NAME}_demo.hdf5")
    scenes = FakeScenes()
    source = LiberoHdf5Source(tmp_path / f"{NAME}_demo.hdf5", scenes=scenes)
    refs = source.demos()
    assert [(r.demo_id, r.instruction, r.task, r.suite) for r in refs] == [
        ("demo_0", INSTRUCTION, TASK, "libero_spatial"),
        ("demo_1", INSTRUCTION, TASK, "libero_spatial"),
    ]
    for ref, demo in zip(refs, raw, strict=True):
        ep = source.load(ref)
        n = len(demo.actions)
        assert ep.length == n - 1  # obs[k] follows actions[k]: it pairs with actions[k + 1]
        np.testing.assert_array_equal(ep.actions, demo.actions[1:])
        np.testing.assert_array_equal(source.actions(ref), demo.actions[1:])
        np.testing.assert_array_equal(ep.frames, demo.agentview[:-1, ::-1, ::-1])
        np.testing.assert_array_equal(ep.grip_positions, demo.ee_pos[:-1])
        np.testing.assert_allclose(
            ep.gripper_width, demo.gripper_states[:-1, 0] - demo.gripper_states[:-1, 1]
        )
        assert ep.wrist_frames is not None and ep.wrist_frames.shape == ep.frames.shape
        assert ep.task == STRUCTURE
        assert ep.meta == {
            "source": str(ref.where["file"]),
            "format": "libero",
            "demo": ref.demo_id,
            "task": TASK,
            "suite": "libero_spatial",
        }
        pixels = ep.camera.to_pixels(ep.grip_positions)
        assert all(_marker_at(f, c, r) for f, (c, r) in zip(ep.frames, pixels, strict=True))
        stored = pixels_in_orientation(pixels, "opengl", 64, 64)
        assert all(_marker_at(f, c, r) for f, (c, r) in zip(demo.agentview[:-1], stored, strict=True))
    assert scenes.cameras == [(TASK, 64, 64)] * 2


def test_libero_folder_reads_every_file_with_prefixed_ids(tmp_path: Path) -> None:
    folder = tmp_path / "libero_spatial"
    folder.mkdir()
    _libero(folder / f"{NAME}_demo.hdf5")
    _libero(folder / "other_demo.hdf5", ("plain",))
    ids = [r.demo_id for r in LiberoHdf5Source(folder, scenes=FakeScenes()).demos()]
    assert ids == ["other_demo/demo_0", f"{NAME}_demo/demo_0", f"{NAME}_demo/demo_1"]


def _break(path: Path, edit: str) -> None:
    with h5py.File(path, "a") as fh:
        if edit == "actions":
            del fh["data/demo_0/actions"]
        elif edit == "problem_info":
            del fh["data"].attrs["problem_info"]
        elif edit == "convention":
            fh["data"].attrs["macros_image_convention"] = "sideways"
        elif edit == "ee_pos":
            del fh["data/demo_0/obs/ee_pos"]
            fh["data/demo_0/obs/ee_pos"] = np.zeros((3, 3))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ("actions", "demo 'demo_0': {path}: missing dataset '/data/demo_0/actions'"),
        ("ee_pos", "demo 'demo_0': {path}: 'obs/ee_pos' has 3 rows but 'actions' has 32"),
        ("problem_info", "{path}: missing attribute 'data.problem_info' (not a LIBERO demo file)"),
        (
            "convention",
            "{path}: attribute 'data.macros_image_convention' must be one of ['opencv', 'opengl'], "
            "actual value: 'sideways'",
        ),
    ],
)
def test_libero_format_errors_name_the_file_and_key(tmp_path: Path, edit: str, message: str) -> None:
    path = tmp_path / f"{NAME}_demo.hdf5"
    _libero(path, ("plain",))
    _break(path, edit)
    source = LiberoHdf5Source(path, scenes=FakeScenes())
    with pytest.raises(SourceError, match=re.escape(message.format(path=path))):
        source.load(source.demos()[0])


def test_unknown_task_cannot_rebuild_its_camera(tmp_path: Path) -> None:
    path = tmp_path / "mystery_demo.hdf5"
    demos = [synthetic_libero_demo(0)]
    write_libero_hdf5(
        path,
        demos,
        instruction="do it",
        bddl_file_name="/x/bddl_files/libero_90/mystery.bddl",
        bddl_content=BDDL_CONTENT,
        problem_name="p",
    )
    source = LiberoHdf5Source(path, scenes=FakeScenes())
    (ref,) = source.demos()
    assert (ref.task, ref.suite) == (None, "libero_90")
    with pytest.raises(
        SourceError, match=re.escape("no task of the installed LIBERO benchmark matches this file")
    ):
        source.load(ref)


# -- the no-noops regeneration ------------------------------------------------------------------


def test_no_noops_reads_gapped_demos_without_attributes(tmp_path: Path) -> None:
    folder = tmp_path / "libero_spatial_no_noops"
    folder.mkdir()
    demos = {i: synthetic_libero_demo(i) for i in (0, 2, 10)}
    write_nonoops_hdf5(folder / f"{NAME}_demo.hdf5", demos)
    with h5py.File(folder / f"{NAME}_demo.hdf5") as fh:
        assert dict(fh["data"].attrs) == {}
    source = NoNoopsSource(folder / f"{NAME}_demo.hdf5", scenes=FakeScenes())
    refs = source.demos()
    assert [r.demo_id for r in refs] == ["demo_0", "demo_2", "demo_10"]  # by number, gaps kept
    assert {(r.instruction, r.task, r.suite) for r in refs} == {(INSTRUCTION, TASK, "libero_spatial")}
    for ref in refs:
        ep = source.load(ref)
        demo = demos[int(ref.demo_id.split("_")[1])]
        np.testing.assert_array_equal(ep.actions, demo.actions)  # obs before the action: no shift
        np.testing.assert_array_equal(ep.frames, demo.agentview[:, ::-1, ::-1])
        assert ep.task == STRUCTURE and ep.meta["format"] == "no-noops"


def test_no_noops_unknown_task_keeps_the_instruction_of_its_name(tmp_path: Path) -> None:
    path = tmp_path / "KITCHEN_SCENE3_turn_on_the_stove_demo.hdf5"
    write_nonoops_hdf5(path, {0: synthetic_libero_demo(0)})
    (ref,) = NoNoopsSource(path, scenes=FakeScenes()).demos()
    assert (ref.instruction, ref.task) == ("turn on the stove", None)


# -- detection ------------------------------------------------------------------------------------


def test_detect_source_kinds(tmp_path: Path) -> None:
    _libero(tmp_path / "a_demo.hdf5", ("plain",))
    write_nonoops_hdf5(tmp_path / "b_demo.hdf5", {0: synthetic_libero_demo(0)})
    with h5py.File(tmp_path / "c.hdf5", "w") as fh:
        fh.create_group("data").attrs["format"] = "spr-demos"
    write_lerobot_v21(tmp_path / "lr", [lerobot_episode(synthetic_libero_demo(0))], camera_dtype="image")
    assert [detect_source(tmp_path / n) for n in ("a_demo.hdf5", "b_demo.hdf5", "c.hdf5", "lr")] == [
        "libero",
        "no-noops",
        "harness",
        "lerobot",
    ]
    with pytest.raises(SourceError, match=re.escape(f"{tmp_path / 'none'}: no such file or folder")):
        detect_source(tmp_path / "none")
    with pytest.raises(ValueError, match=re.escape("kind must be 'auto' or one of")):
        open_source(tmp_path / "a_demo.hdf5", "rlds")


# -- LeRobot --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def lerobot_demos() -> list:
    return [synthetic_libero_demo(i, kind) for i, kind in enumerate(("plain", "drop"))]


@pytest.mark.parametrize("version", ["v2.1", "v3.0"])
def test_lerobot_video_episodes_decode_in_order(tmp_path: Path, lerobot_demos: list, version: str) -> None:
    episodes = [lerobot_episode(d) for d in lerobot_demos]
    writer = write_lerobot_v21 if version == "v2.1" else write_lerobot_v30
    writer(tmp_path / "ds", episodes)
    assert list((tmp_path / "ds").rglob("*.mp4"))
    source = LeRobotSource(tmp_path / "ds", scenes=FakeScenes())
    refs = source.demos()
    assert [(r.demo_id, r.instruction, r.task, r.suite) for r in refs] == [
        ("episode_000000", INSTRUCTION, TASK, "libero_spatial"),
        ("episode_000001", INSTRUCTION, TASK, "libero_spatial"),
    ]
    for ref, want in zip(refs, episodes, strict=True):
        ep = source.load(ref)
        np.testing.assert_array_equal(ep.actions, want.actions.astype(np.float64))
        np.testing.assert_array_equal(ep.grip_positions, want.state[:, :3].astype(np.float64))
        np.testing.assert_allclose(ep.gripper_width, (want.state[:, 6] - want.state[:, 7]).astype(np.float64))
        assert ep.frames.shape == want.image.shape and ep.wrist_frames.shape == want.wrist.shape
        assert np.abs(ep.frames.astype(int) - want.image).mean() < 6  # AV1 at crf 30 is lossy
        pixels = ep.camera.to_pixels(ep.grip_positions)  # the square is still under the track
        assert all(f[int(r), int(c)].mean() > 128 for f, (c, r) in zip(ep.frames, pixels, strict=True))
        assert ep.meta["format"] == f"lerobot-{version}"


def test_lerobot_image_features_read_exactly(tmp_path: Path, lerobot_demos: list) -> None:
    episodes = [lerobot_episode(d) for d in lerobot_demos]
    write_lerobot_v21(tmp_path / "pi", episodes, camera_dtype="image")  # physical-intelligence/libero
    source = LeRobotSource(tmp_path / "pi", scenes=FakeScenes())
    assert (source.image_key, source.wrist_key, source.state_key, source.action_key) == (
        "image",
        "wrist_image",
        "state",
        "actions",
    )
    ep = source.load(source.demos()[1])
    np.testing.assert_array_equal(ep.frames, episodes[1].image)
    np.testing.assert_array_equal(ep.wrist_frames, episodes[1].wrist)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ("no-info", "{root}: no meta/info.json: not a LeRobot dataset folder"),
        ("version", "{root}/meta/info.json: codebase_version must be v2.x or v3.0, actual value: 'v1.6'"),
        ("state", "{root}/meta/info.json: no state feature 'observation.state or state'"),
    ],
)
def test_lerobot_format_errors(tmp_path: Path, lerobot_demos: list, edit: str, message: str) -> None:
    root = tmp_path / "pi"
    write_lerobot_v21(root, [lerobot_episode(lerobot_demos[0])], camera_dtype="image")
    info = json.loads((root / "meta/info.json").read_text())
    if edit == "no-info":
        (root / "meta/info.json").unlink()
    elif edit == "version":
        info["codebase_version"] = "v1.6"
    elif edit == "state":
        del info["features"]["state"]
    if edit != "no-info":
        (root / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(SourceError, match=re.escape(message.format(root=root))):
        LeRobotSource(root, scenes=FakeScenes())


# -- streaming and resume ---------------------------------------------------------------------------


class CountingSource(LiberoHdf5Source):
    loads = 0

    def load(self, ref):  # type: ignore[no-untyped-def]
        CountingSource.loads += 1
        return super().load(ref)


def test_lazy_episodes_stream_and_a_resume_loads_nothing(tmp_path: Path) -> None:
    path = tmp_path / f"{NAME}_demo.hdf5"
    _libero(path, ("plain", "drop", "empty"))
    source = CountingSource(path, scenes=FakeScenes())
    episodes = LazyEpisodes(source)
    assert episodes.demo_ids == ["demo_0", "demo_1", "demo_2"] and CountingSource.loads == 0
    assert isinstance(episodes[1:], LazyEpisodes) and episodes[1:].demo_ids == ["demo_1", "demo_2"]
    summary = write_records(
        episodes, tmp_path / "out", CurationPipeline(), settings={}, demos_per_shard=1, progress=False
    )
    assert (summary.written, summary.skipped_demos, CountingSource.loads) == (3, (), 3)
    for rec in RecordDataset(tmp_path / "out"):  # re-grasp demos are curated, not refused
        assert parse_plan(rec.text) == rec.plan
    again = write_records(
        episodes, tmp_path / "out", CurationPipeline(), settings={}, demos_per_shard=1, progress=False
    )
    assert (again.written, again.skipped, CountingSource.loads) == (0, 3, 3)


def test_source_errors_pickle() -> None:
    import pickle

    err = SourceError("a.hdf5", "missing dataset 'actions'", demo="demo_0", frame=3)
    back = pickle.loads(pickle.dumps(err))
    assert (str(back), back.path, back.demo, back.frame) == (str(err), "a.hdf5", "demo_0", 3)
