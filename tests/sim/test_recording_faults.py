"""Recovery demos: ``spr collect --faults`` on LIBERO-Object records a drop, the re-grasp and the
fault attribute, and the curated count regresses at the drop; fault-free episodes are unchanged."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from spr_reference.cli import main
from spr_reference.conditions.fault_kinds import named_fault
from spr_reference.curation import CurationPipeline, read_hdf5_episodes
from spr_reference.demos.recording import Demo, read_demos
from spr_reference.sim.env import EnvConfig, make_env

pytestmark = pytest.mark.sim

TASK = "libero_object/0"


def _collect(out: Path, *flags: str) -> Path:
    assert main(["collect", "--task", TASK, "--episodes", "1", "--out", str(out), "--quiet", *flags]) == 0
    return out


@pytest.fixture(scope="module")
def recovery(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("recovery") / "drop.hdf5"
    return _collect(out, "--image-size", "0", "--faults", "drop-lifted")


@pytest.fixture(scope="module")
def demo(recovery: Path) -> Demo:
    (demo,) = read_demos(recovery).demos
    return demo


def test_the_demo_succeeds_and_says_which_fault_it_carries(recovery: Path, demo: Demo) -> None:
    assert demo.success and demo.init_seed == 0
    fault = demo.fault
    assert fault is not None
    assert fault["kind"] == "drop-lifted" and fault["spec"] == named_fault("drop-lifted").model_dump(
        mode="json"
    )
    assert fault["object"] == "alphabet_soup_1"
    assert 0 < fault["step"] < demo.num_samples
    assert (demo.actions[fault["step"] : fault["step"] + 15, 6] == -1).all()  # the forced opening is recorded
    assert demo.actions[fault["step"] - 1, 6] > 0  # it held the object just before
    assert read_demos(recovery).env_args["faults"] == {"kinds": ["drop-lifted"], "every": 1}


def test_the_states_show_lifted_dropped_and_lifted_again(demo: Demo) -> None:
    assert demo.fault is not None
    obj, step = demo.fault["object"], demo.fault["step"]
    env = make_env(TASK, EnvConfig(image_size=64))
    try:
        z = []
        for state in demo.states:
            env.set_state(state)
            z.append(float(env.object_pose(obj).pos[2]))
    finally:
        env.close()
    rise = np.asarray(z) - z[0]
    assert np.isclose(z[step], demo.fault["position"][2], atol=1e-5)  # "where": the recorded state
    assert rise[step] > 0.05  # dropped in transport, 5 cm up
    back = step + int(np.argmax(rise[step:] < 0.01))
    assert back > step and rise[back] < 0.01  # fell back near the table
    assert rise[back:].max() > 0.1  # lifted again, and carried to the basket


def test_the_curated_count_rises_at_the_drop_until_the_regrasp(recovery: Path, demo: Demo) -> None:
    assert demo.fault is not None
    step = demo.fault["step"]
    (episode,) = read_hdf5_episodes(recovery)
    assert episode.meta["fault"] == demo.fault
    curated = CurationPipeline(rewind=None, depth=None).curate(episode)
    pick, place = curated.segments
    (retry,) = pick.retries
    assert retry.end < step == retry.regress < pick.end < place.end  # the first grasp, then the re-grasp
    count = dict(zip(curated.forward.frames.tolist(), curated.forward.count.tolist(), strict=True))
    assert count[retry.end] == 2 and count[retry.end + 1] == 1  # held: only the place is left
    assert count[step - 1] == 1 and count[step] == 2  # dropped: the pick is ahead again
    assert {count[t] for t in range(step, pick.end + 1)} == {2}  # until the re-grasp closes
    assert count[pick.end + 1] == 1 and count[place.end + 1] == 0
    # the recorded gripper commands the fault forced (open) are no record's labels
    duration = demo.fault["spec"]["duration"]
    assert (demo.actions[step : step + duration, 6] == -1).all()
    forward = [r for r in curated.records() if r.kind == "forward"]
    assert {r.frame for r in forward} == set(range(len(demo.actions))) - set(range(step - 7, step + duration))


def test_fault_free_episodes_are_recorded_as_without_faults(tmp_path: Path) -> None:
    flags = [
        "collect",
        "--task",
        "lift",
        "--image-size",
        "0",
        "--max-steps",
        "120",
        "--keep-failed",
        "--quiet",
    ]
    plain = tmp_path / "plain.hdf5"
    assert main([*flags, "--episodes", "1", "--start-state", "1", "--out", str(plain)]) == 0
    knocked = ["--faults", "knock", "--fault-every", "2"]  # episode 0 knocked, episode 1 not
    assert main([*flags, "--episodes", "2", "--out", str(tmp_path / "mixed.hdf5"), *knocked]) == 0
    mixed = read_demos(tmp_path / "mixed.hdf5")
    by_seed = {d.init_seed: d for d in (*mixed.demos, *mixed.failed)}
    assert (
        by_seed[0].fault is not None
        and by_seed[0].fault["kind"] == "knock"
        and by_seed[0].fault["step"] == 10
    )
    clean, reference = by_seed[1], read_demos(plain).demos[0]
    assert clean.fault is None and reference.fault is None
    for name in ("states", "actions", "dones"):
        np.testing.assert_array_equal(getattr(clean, name), getattr(reference, name))
    for key, value in reference.obs.items():
        np.testing.assert_array_equal(clean.obs[key], value)
    with h5py.File(plain, "r") as f:
        assert "fault" not in f["data/demo_0"].attrs
        assert "faults" not in json.loads(f["data"].attrs["env_args"])
