"""Depth and wrist recording: metric depth, the HDF5 round trip and reader errors, and end to end
through curation, training and the policy."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from spr_reference.cli import main
from spr_reference.demos.recording import (
    DEPTH_KEY,
    IMAGE_KEY,
    WRIST_CAMERA,
    WRIST_KEY,
    DemoFileError,
    DemoRecorder,
    DemoWriter,
    read_demos,
)
from spr_reference.sim.camera import render_with_depth
from spr_reference.sim.env import SimEnv

SIZE = 64


@pytest.fixture(scope="module")
def depth_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("depth") / "lift.hdf5"
    args = ["collect", "--task", "lift", "--episodes", "2", "--out", str(out), "--image-size", str(SIZE)]
    assert main([*args, "--depth", "--wrist", "--quiet"]) == 0
    return out


def _table_depth(env: SimEnv, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Depth (metres along the view axis) of the table plane at every pixel centre, and which
    pixels' rays hit the table top inside its extent."""
    cam = env.camera_model()
    focal = 0.5 * size / np.tan(np.radians(cam.fovy_deg) / 2)
    rows, cols = np.mgrid[0:size, 0:size] + 0.5
    x = ((size - cols) - size / 2) / focal  # policy columns are mirrored (see camera.py)
    y = (size / 2 - rows) / focal
    rays = np.stack([x, y, -np.ones_like(x)], axis=-1) @ cam.rotation.T  # world direction per unit depth
    top = env.raw_env.table_offset[2]
    depth = (top - cam.position[2]) / rays[..., 2]
    hit = cam.position + depth[..., None] * rays
    half = np.asarray(env.raw_env.table_full_size[:2]) / 2 - 0.02
    inside = (np.abs(hit[..., :2] - env.raw_env.table_offset[:2]) < half).all(axis=-1) & (depth > 0)
    return depth, inside


@pytest.mark.sim
def test_recorded_depth_is_metric_and_plausible(depth_file: Path, lift_env: SimEnv) -> None:
    demo = read_demos(depth_file).demos[0]
    depth = demo.obs[DEPTH_KEY]
    assert depth.dtype == np.float16 and depth.shape == (demo.num_samples, SIZE, SIZE)
    lift_env.set_state(demo.states[0])
    image, live = render_with_depth(lift_env, size=SIZE)  # one render call: the recorded frame again
    np.testing.assert_array_equal(image, lift_env.render(size=SIZE))
    # robosuite recolours the grip-site marker at every step (outside the MuJoCo state), so a
    # replayed frame differs from the recorded one in those few pixels only
    assert (image != demo.obs[IMAGE_KEY][0]).any(axis=-1).mean() < 0.03
    np.testing.assert_allclose(depth[0], live, rtol=2e-3)
    table, inside = _table_depth(lift_env, SIZE)
    error = np.abs(live - table)[inside]
    assert inside.sum() > 0.3 * SIZE * SIZE
    assert 0.5 < float(np.median(table[inside])) < 1.5  # the agentview camera is about a metre away
    assert np.median(error) < 0.005 and np.mean(error < 0.01) > 0.8  # the arm hides a few table pixels
    cube = lift_env.object_pose("cube").pos
    p = lift_env.project(cube, SIZE)
    r, c = int(p.row), int(p.col)
    assert p.visible and 0 < live[r, c] <= p.depth + 0.001  # the cube's near face, not its centre
    assert live[r, c] < table[r, c] - 0.01  # nearer than the table behind it
    behind = live[r - 6, c]  # the table a few rows up, farther from the camera
    assert inside[r - 6, c] and behind > live[r, c] + 0.02


@pytest.mark.sim
def test_wrist_frames_are_the_eye_in_hand_camera(depth_file: Path, lift_env: SimEnv) -> None:
    demo = read_demos(depth_file).demos[1]
    wrist = demo.obs[WRIST_KEY]
    assert wrist.dtype == np.uint8 and wrist.shape == (demo.num_samples, SIZE, SIZE, 3)
    k = demo.num_samples // 2
    lift_env.set_state(demo.states[k])
    replayed = lift_env.render(WRIST_CAMERA, size=SIZE)  # up to the recoloured grip-site marker
    assert (wrist[k] != replayed).any(axis=-1).mean() < 0.03
    assert not np.array_equal(wrist[k], demo.obs[IMAGE_KEY][k])


def test_recorder_needs_an_image_size_for_depth_and_wrist() -> None:
    with pytest.raises(ValueError, match=re.escape("depth=True needs image_size > 0, actual value: 0")):
        DemoRecorder(depth=True)
    with pytest.raises(ValueError, match=re.escape("wrist=True needs image_size > 0, actual value: 0")):
        DemoRecorder(wrist=True)


@pytest.mark.parametrize("flag", ["--depth", "--wrist"])
def test_collect_refuses_depth_without_images(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, flag: str
) -> None:
    args = ["collect", "--task", "lift", "--episodes", "1", "--out", str(tmp_path / "x.hdf5"), flag]
    assert main([*args, "--image-size", "0"]) == 2
    assert f"{flag} needs --image-size > 0 (the policy image size), actual value: 0" in caplog.text
    assert not (tmp_path / "x.hdf5").exists()


def _write(path: Path, n: int, extra: dict[str, np.ndarray]) -> None:
    obs = {"eef_pos": np.zeros((n, 3)), "eef_quat": np.zeros((n, 4)), "gripper_qpos": np.zeros((n, 2)),
           "joint_pos": np.zeros((n, 7)), "grip_pixel": np.zeros((n, 2), np.int16),
           IMAGE_KEY: np.zeros((n, 8, 8, 3), np.uint8), **extra}  # fmt: skip
    with DemoWriter(path, task="lift", instruction="pick up the red cube", env_args={}) as w:
        w.add(np.zeros((n, 4)), np.zeros((n, 7)), obs, success=True, init_state=0, instruction="lift")


def test_hdf5_round_trip_with_depth_and_wrist(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 3.0, size=(5, 8, 8)).astype(np.float16)
    wrist = rng.integers(0, 255, size=(5, 8, 8, 3), dtype=np.uint8)
    _write(tmp_path / "d.hdf5", 5, {DEPTH_KEY: depth, WRIST_KEY: wrist})
    demo = read_demos(tmp_path / "d.hdf5").demos[0]
    np.testing.assert_array_equal(demo.obs[DEPTH_KEY], depth)
    np.testing.assert_array_equal(demo.obs[WRIST_KEY], wrist)
    _write(tmp_path / "f32.hdf5", 5, {DEPTH_KEY: depth.astype(np.float32)})  # float32 is read too
    assert read_demos(tmp_path / "f32.hdf5").demos[0].obs[DEPTH_KEY].dtype == np.float32
    _write(tmp_path / "old.hdf5", 5, {})  # files without them read as before
    assert set(read_demos(tmp_path / "old.hdf5").demos[0].obs) == {
        "eef_pos", "eef_quat", "gripper_qpos", "joint_pos", "grip_pixel", IMAGE_KEY}  # fmt: skip


DEPTH_AT = "/data/demo_0/obs/agentview_depth: "
WRIST_AT = "/data/demo_0/obs/eye_in_hand_image: "
F16, F32 = np.float16, np.float32


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        (DEPTH_KEY, np.ones((5, 8, 7), F16), "must match the policy image size (8, 8), actual: (8, 7)"),
        (
            DEPTH_KEY,
            np.ones((4, 8, 8), F16),
            "must be float16 or float32 (5, H, W), actual: (4, 8, 8) float16",
        ),
        (
            DEPTH_KEY,
            np.ones((5, 8, 8, 1), F32),
            "must be float16 or float32 (5, H, W), actual: (5, 8, 8, 1) float32",
        ),
        (
            DEPTH_KEY,
            np.ones((5, 8, 8), np.uint16),
            "must be float16 or float32 (5, H, W), actual: (5, 8, 8) uint16",
        ),
        (DEPTH_KEY, np.zeros((5, 8, 8), F32), "must hold finite positive distances (metres)"),
        (WRIST_KEY, np.zeros((5, 8, 8), np.uint8), "must be uint8 (5, H, W, 3), actual: (5, 8, 8) uint8"),
        (
            WRIST_KEY,
            np.zeros((5, 16, 16, 3), np.uint8),
            "must match the policy image size (8, 8), actual: (16, 16)",
        ),
    ],
)
def test_reader_rejects_bad_depth_and_wrist(
    tmp_path: Path, key: str, value: np.ndarray, message: str
) -> None:
    message = (DEPTH_AT if key == DEPTH_KEY else WRIST_AT) + message
    path = tmp_path / "bad.hdf5"
    _write(path, 5, {key: value})
    with pytest.raises(DemoFileError, match=re.escape(message)):
        read_demos(path)


@pytest.mark.sim
def test_collect_curate_train_and_answer_with_depth_and_wrist(
    depth_file: Path, lift_env: SimEnv, tmp_path: Path
) -> None:
    pytest.importorskip("torch")
    pytest.importorskip("safetensors")
    from spr_reference.curation import RecordDataset
    from spr_reference.model.config import ModelConfig, TrainConfig
    from spr_reference.model.grammar import AnswerSpec
    from spr_reference.model.policy import SPRPolicy
    from spr_reference.model.records import load_samples
    from spr_reference.model.train import train

    records = tmp_path / "records"
    assert main(["curate", str(depth_file), str(records), "--quiet"]) == 0
    ds = RecordDataset(records)
    assert ds.settings["depth_grid"] == 10 and ds.settings["wrist"] is True
    rec = ds[len(ds) - 1]  # a rewind record
    assert rec.kind == "rewind" and len(rec.plan.depth) == 100 and rec.wrist_image.shape == (SIZE, SIZE, 3)
    samples = load_samples(records)
    assert all(s.wrist_image is not None and len(s.plan.depth) == 100 for s in samples)

    answer = AnswerSpec(chunk=2, depth_tokens=100)
    model = ModelConfig(image_size=32, wrist=True, channels=(8, 16), grid=4, wrist_grid=2, d_model=32,
                        layers=1, heads=2, max_answer_tokens=320, answer=answer)  # fmt: skip
    config = TrainConfig(model=model, steps=3, batch_size=8, val_fraction=0.0, progress=False, threads=1,
                         warmup_steps=0, checkpoint_every=10)  # fmt: skip
    result = train(samples, config, tmp_path / "run", log=lambda _: None)
    policy = SPRPolicy.from_checkpoint(result.model_path)
    observation = lift_env.reset(0)
    observation = dataclasses.replace(observation, wrist_image=lift_env.render(WRIST_CAMERA, size=SIZE))
    out = policy(observation, lift_env.instruction)
    assert out.plan.depth is not None and len(out.plan.depth) == 100
    assert out.text.startswith("The depth map of the first image is <DEPTH_START>")
    assert out.actions.shape == (2, 7)
