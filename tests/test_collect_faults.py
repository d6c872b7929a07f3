"""``spr collect --faults``: flag checks, the fault schedule, the shared fault table, the ``fault``
attribute of a demo file and the recipe's pass-through (no simulator; the recorded demos
themselves are checked in ``tests/sim/test_recording_faults.py``)."""

from __future__ import annotations

import json
import re
import types
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

pytest.importorskip("h5py")

import h5py

from reliability._files import demo_arrays
from spr_reference.cli import main
from spr_reference.collect import fault_schedule
from spr_reference.conditions.fault_kinds import FAULT_KINDS, FaultSchedule, named_fault
from spr_reference.conditions.faults import (
    BlockArm,
    DropObject,
    KnockObject,
    PushArm,
    Trigger,
)
from spr_reference.demos.recording import DemoFileError, DemoWriter, read_demos

_VALID = "valid kinds: drop, drop-lifted, knock, push, block"

BAD_FLAGS = [
    (["--faults", "dorp"], f"--faults 'dorp': unknown fault kind 'dorp'; {_VALID}"),
    (["--faults", "drop,kick"], f"--faults 'drop,kick': unknown fault kind 'kick'; {_VALID}"),
    (["--faults", "Drop"], f"--faults 'Drop': unknown fault kind 'Drop'; {_VALID}"),
    (
        ["--faults", "drop,,knock"],
        "--faults 'drop,,knock': empty fault kind (separate kinds by single commas, e.g. drop,knock)",
    ),
    (["--faults", ""], "--faults '': empty fault kind (separate kinds by single commas, e.g. drop,knock)"),
    (
        ["--faults", "drop,"],
        "--faults 'drop,': empty fault kind (separate kinds by single commas, e.g. drop,knock)",
    ),
    (["--faults", "drop", "--fault-every", "0"], "--fault-every must be >= 1, actual value: 0"),
    (["--faults", "drop", "--fault-every", "-2"], "--fault-every must be >= 1, actual value: -2"),
    (["--fault-every", "3"], "--fault-every needs --faults (the fault kinds), actual value: 3"),
    (["--fault-every", "0"], "--fault-every must be >= 1, actual value: 0"),
]


@pytest.mark.parametrize(("flags", "message"), BAD_FLAGS)
def test_collect_refuses_bad_fault_flags_before_any_episode(
    flags: list[str], message: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    out = tmp_path / "demos.hdf5"
    assert main(["collect", "--task", "lift", "--episodes", "1", "--out", str(out), "--quiet", *flags]) == 2
    assert message in caplog.text
    assert not list(tmp_path.iterdir())  # nothing ran, nothing written


@pytest.mark.parametrize(("flags", "message"), BAD_FLAGS)
def test_fault_schedule_messages(flags: list[str], message: str) -> None:
    values = dict(zip(flags[::2], flags[1::2], strict=True))
    every = values.get("--fault-every")
    with pytest.raises(ValueError, match=re.escape(message)):
        fault_schedule(values.get("--faults"), None if every is None else int(every))


@pytest.mark.parametrize(
    ("faults", "every", "expected"),
    [
        (None, None, None),
        ("drop", None, FaultSchedule(("drop",), 1)),
        (" drop , knock ", 3, FaultSchedule(("drop", "knock"), 3)),
        ("drop,drop,knock", 1, FaultSchedule(("drop", "drop", "knock"), 1)),
        ("drop-lifted", 1, FaultSchedule(("drop-lifted",), 1)),
    ],
)
def test_fault_schedule_accepts(
    faults: str | None, every: int | None, expected: FaultSchedule | None
) -> None:
    assert fault_schedule(faults, every) == expected


@pytest.mark.parametrize(
    ("kinds", "every", "first"),
    [
        (("drop",), 1, ["drop"] * 7),
        (("drop", "knock"), 1, ["drop", "knock", "drop", "knock", "drop", "knock", "drop"]),
        (("drop", "knock"), 3, ["drop", None, None, "knock", None, None, "drop"]),
        (("knock",), 7, ["knock", None, None, None, None, None, None]),
    ],
)
def test_schedule_table(kinds: tuple[str, ...], every: int, first: list[str | None]) -> None:
    assert [FaultSchedule(kinds, every).kind_for(n) for n in range(7)] == first


@given(
    kinds=st.lists(st.sampled_from(FAULT_KINDS), min_size=1, max_size=4).map(tuple),
    every=st.integers(1, 9),
    episodes=st.integers(0, 200),
)
def test_schedule_properties(kinds: tuple[str, ...], every: int, episodes: int) -> None:
    schedule = FaultSchedule(kinds, every)
    got = [schedule.kind_for(n) for n in range(episodes)]
    assert [n for n, k in enumerate(got) if k is not None] == list(range(0, episodes, every))
    faulted = [k for k in got if k is not None]
    assert faulted == [kinds[i % len(kinds)] for i in range(len(faulted))]  # the kinds in turn
    assert schedule.settings() == {"kinds": list(kinds), "every": every}


def test_the_named_faults_are_the_eval_suites_specs() -> None:
    from spr_reference.eval.suites import suite_setup

    # pinned: recorded results of the faults/drop suites replay these exact specs
    assert named_fault("drop") == DropObject(trigger=Trigger(on="grasped", delay=3), duration=25)
    assert named_fault("drop-lifted") == DropObject(trigger=Trigger(on="lifted"), duration=15)
    assert named_fault("knock") == KnockObject(trigger=Trigger(at_step=10), distance=0.05)
    assert named_fault("push") == PushArm(trigger=Trigger(at_step=20))
    assert named_fault("block") == BlockArm(trigger=Trigger(at_step=16), duration=30)
    cycle = ("drop", "knock", "push", "block")
    for episode in range(8):
        (spec,) = suite_setup("faults", "lift", episode=episode, seed=0).faults
        assert spec == named_fault(cycle[episode % 4])
        assert suite_setup("drop", "lift", episode=episode, seed=0).faults == (named_fault("drop"),)
    with pytest.raises(ValueError, match=re.escape(f"unknown fault kind 'shake'; {_VALID}")):
        named_fault("shake")
    with pytest.raises(ValueError, match=re.escape("every must be >= 1, actual value: 0")):
        FaultSchedule(("drop",), 0)
    with pytest.raises(ValueError, match=re.escape("a fault schedule needs at least one kind")):
        FaultSchedule(())


FAULT = {
    "kind": "drop-lifted",
    "spec": named_fault("drop-lifted").model_dump(mode="json"),
    "object": "alphabet_soup_1",
    "step": 58,
    "position": [-0.12, -0.24, 0.09],
}


def _write(path: Path, faults: list[dict[str, Any] | None]) -> Path:
    with DemoWriter(path, task="lift", instruction="lift", env_args={}) as writer:
        for i, fault in enumerate(faults):
            states, actions, obs = demo_arrays(seed=i)
            writer.add(
                states,
                actions,
                obs,
                success=True,
                init_state=-1,
                instruction="lift",
                init_seed=i,
                fault=fault,
            )
    return path


def test_the_fault_attribute_round_trips_and_is_absent_without_a_fault(tmp_path: Path) -> None:
    path = _write(tmp_path / "d.hdf5", [FAULT, None])
    faulted, plain = read_demos(path).demos
    assert faulted.fault == FAULT and plain.fault is None
    with h5py.File(path, "r") as f:
        assert "fault" not in f["data/demo_1"].attrs  # fault-free demos are written as before
        assert json.loads(f["data/demo_0"].attrs["fault"]) == FAULT


def test_the_fault_travels_into_the_curated_meta(tmp_path: Path) -> None:
    from spr_reference.curation.hdf5 import read_hdf5_episodes

    faulted, plain = read_hdf5_episodes(_write(tmp_path / "d.hdf5", [FAULT, None]))
    assert faulted.meta["fault"] == FAULT and "fault" not in plain.meta


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("{not json", "/data/demo_0: attribute 'fault' is not valid JSON"),
        ('["drop"]', "/data/demo_0: attribute 'fault' must be a JSON object with a string \"kind\""),
        ('{"kind": 3}', "/data/demo_0: attribute 'fault' must be a JSON object with a string \"kind\""),
    ],
)
def test_the_reader_names_a_bad_fault_attribute(value: str, message: str, tmp_path: Path) -> None:
    path = _write(tmp_path / "d.hdf5", [FAULT])
    with h5py.File(path, "a") as f:
        f["data/demo_0"].attrs["fault"] = value
    with pytest.raises(DemoFileError, match=re.escape(message)):
        read_demos(path)


def test_the_writer_refuses_a_fault_without_a_kind(tmp_path: Path) -> None:
    with pytest.raises(
        ValueError, match=re.escape("fault must have a string 'kind', actual value: {'step': 3}")
    ):
        _write(tmp_path / "d.hdf5", [{"step": 3}])
    assert not list(tmp_path.iterdir())


# -- benchmarks/recipe.py passes the option through -----------------------------------------------


@pytest.fixture(scope="module")
def recipe(benchmark_script) -> types.ModuleType:
    return benchmark_script("recipe")


class _Done:
    """A finished collector process."""

    returncode = 0

    def __init__(self, cmd: list[str], env: dict[str, str]) -> None:
        self.args = cmd

    def poll(self) -> int:
        return 0


def _args(**overrides: Any) -> Any:
    base = dict(demos=6, chunk_demos=15, image_size=128, seed=0, jobs=2, wrist=True, faults=None,
                fault_every=None, render_samples=None, demo_suite=None)  # fmt: skip
    return types.SimpleNamespace(**{**base, **overrides})


def _commands(
    recipe: types.ModuleType, out: Path, monkeypatch: pytest.MonkeyPatch, **flags: Any
) -> list[list[str]]:
    started: list[list[str]] = []

    def popen(cmd: list[str], env: dict[str, str]) -> _Done:
        started.append(cmd)
        return _Done(cmd, env)

    monkeypatch.setattr(recipe.subprocess, "Popen", popen)
    monkeypatch.setattr(recipe.time, "sleep", lambda seconds: None)
    recipe.collect(["libero_object/0"], out, _args(**flags))
    return started


def test_recipe_passes_the_faults_to_spr_collect(
    recipe: types.ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (cmd,) = _commands(recipe, tmp_path, monkeypatch, faults="drop,knock", fault_every=3)
    assert cmd[cmd.index("--faults") + 1 :][:3] == ["drop,knock", "--fault-every", "3"]
    (plain,) = _commands(recipe, tmp_path / "plain", monkeypatch)
    assert "--faults" not in plain and "--fault-every" not in plain


def test_recipe_passes_the_demo_suite_to_spr_collect_and_refuses_other_files(
    recipe: types.ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (cmd,) = _commands(recipe, tmp_path, monkeypatch, demo_suite="robot-init")
    assert cmd[cmd.index("--suite") + 1] == "robot-init"
    (plain,) = _commands(recipe, tmp_path / "plain", monkeypatch)
    assert "--suite" not in plain
    with pytest.raises(SystemExit, match=re.escape("recipe: --demo-suite must be one of camera, robot-init")):
        recipe.check_demo_suite("drop")
    recipe.check_demo_suite(None)
    recipe.check_demo_suite("layout")
    demos = tmp_path / "mixed" / "demos"
    demos.mkdir(parents=True)
    with DemoWriter(demos / "libero_object_0_c0.hdf5", task="t", instruction="i", env_args={}):
        pass  # collected without a suite
    with pytest.raises(SystemExit, match=re.escape("was collected under suite None, not layout")):
        _commands(recipe, tmp_path / "mixed", monkeypatch, demo_suite="layout")
    assert _commands(recipe, tmp_path / "mixed", monkeypatch) == []  # the same (no) suite: resumed


def test_recipe_refuses_bad_fault_flags_and_mixed_demo_files(
    recipe: types.ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with pytest.raises(SystemExit, match=re.escape("recipe: --fault-every must be >= 1, actual value: 0")):
        recipe.fault_settings(_args(faults="drop", fault_every=0))
    with pytest.raises(
        SystemExit, match=re.escape(f"recipe: --faults 'drpo': unknown fault kind 'drpo'; {_VALID}")
    ):
        recipe.fault_settings(_args(faults="drpo"))
    demos = tmp_path / "demos"
    demos.mkdir()
    with DemoWriter(demos / "libero_object_0_c0.hdf5", task="t", instruction="i", env_args={}):
        pass  # collected without faults
    with pytest.raises(
        SystemExit,
        match=re.escape(
            "with faults None and render_samples None, not {'kinds': ['drop'], 'every': 1} and None"
        ),
    ):
        _commands(recipe, tmp_path, monkeypatch, faults="drop")
    assert _commands(recipe, tmp_path, monkeypatch) == []  # same settings: resumed, nothing to collect


def test_recipe_collects_in_chunks_with_their_own_seeds_and_the_configs_frames(
    recipe: types.ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cmds = _commands(recipe, tmp_path, monkeypatch, demos="40", render_samples=0)

    def flag(cmd: list[str], name: str) -> str:
        return cmd[cmd.index(name) + 1]

    flags = [(flag(c, "--episodes"), flag(c, "--start-state"), Path(flag(c, "--out")).name) for c in cmds]
    assert flags == [("15", "0", "libero_object_0_c0.hdf5"), ("25", "1000", "libero_object_0_c1.hdf5")]
    assert all(flag(c, "--render-samples") == "0" for c in cmds)
    # a chunk on disk with other multisamples is refused, naming both settings
    with DemoWriter(tmp_path / "demos" / "libero_object_0_c0.hdf5", task="t", instruction="i",
                    env_args={"config": {"render_samples": 4}}):  # fmt: skip
        pass
    with pytest.raises(SystemExit, match=re.escape("render_samples 4, not None and 0")):
        _commands(recipe, tmp_path, monkeypatch, demos="40", render_samples=0)


def test_recipe_orders_chunks_task_by_task_and_names_bad_counts(recipe: types.ModuleType) -> None:
    args = _args(demos="20,35", chunk_demos=10)
    assert recipe.demo_chunks(["a", "b"], args) == [
        ("a", 0, 10),
        ("b", 0, 10),
        ("a", 1, 10),
        ("b", 1, 10),
        ("b", 2, 15),
    ]
    for bad, shown in (
        ("3,4,5", "one per task (2)"),
        ("x", "comma list of integers"),
        ("0", "one count >= 1"),
    ):
        with pytest.raises(SystemExit, match=re.escape(shown)):
            recipe.demo_chunks(["a", "b"], _args(demos=bad))


@pytest.mark.parametrize(
    ("variant", "train_dir", "checkpoint", "policy", "eval_dir"),
    [
        ("full", "train", "libero_object.safetensors", "spr+no-monitor", "eval"),
        ("baseline", "train-baseline", "libero_object-baseline.safetensors", "baseline", "eval-baseline"),
        (
            "no_rewind",
            "train-no_rewind",
            "libero_object-no_rewind.safetensors",
            "no-rewind",
            "eval-no_rewind",
        ),
    ],
)
def test_recipe_trains_exports_and_evaluates_the_variant_it_is_given(
    recipe: types.ModuleType,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    variant: str,
    train_dir: str,
    checkpoint: str,
    policy: str,
    eval_dir: str,
) -> None:
    import spr_reference.model as model

    ran: list[list[str]] = []
    exported: list[tuple[Path, Path]] = []
    records = [tmp_path / "records" / "libero_object_0_c0"]
    monkeypatch.setattr(recipe, "collect", lambda tasks, out, args: None)
    monkeypatch.setattr(recipe, "curate", lambda tasks, out, args: records)
    monkeypatch.setattr(recipe, "_run", ran.append)
    monkeypatch.setattr(model, "export_checkpoint", lambda src, dst: exported.append((Path(src), Path(dst))))
    argv = ["recipe.py", "libero_object", "--out", str(tmp_path), "--variant", variant]
    monkeypatch.setattr(recipe.sys, "argv", argv)
    recipe.main()
    train, evaluate = ran
    assert train[train.index("--variant") + 1] == variant
    assert train[train.index("--out") + 1] == str(tmp_path / train_dir)
    assert exported == [(tmp_path / train_dir / "model.safetensors", tmp_path / "checkpoints" / checkpoint)]
    assert evaluate[evaluate.index("--policies") + 1] == policy
    assert evaluate[evaluate.index("--out") + 1] == str(tmp_path / eval_dir)
    assert evaluate[evaluate.index("--checkpoints") + 1] == str(tmp_path / "checkpoints")


def test_recipe_refuses_a_variant_no_policy_plays(
    recipe: types.ModuleType, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(recipe.sys, "argv", ["recipe.py", "libero_object", "--variant", "no_semantics"])
    with pytest.raises(SystemExit):
        recipe.main()


@pytest.mark.parametrize("suite", ["libero_object", "libero_spatial", "libero_10", "lift", "stack"])
def test_every_recipe_suite_has_a_valid_config_and_only_expert_tasks(
    recipe: types.ModuleType, suite: str
) -> None:
    from spr_reference.model.config import load_train_config
    from spr_reference.sim.tasks import EXPERT_TASKS, get_task

    tasks = recipe.SUITES[suite]
    assert tasks and set(tasks) <= set(EXPERT_TASKS)
    config = load_train_config(recipe.default_config(suite))
    longest = max(len(get_task(t).instruction.split()) for t in tasks)
    assert config.model.max_instruction_tokens >= min(longest, 16)  # the words that tell tasks apart


def test_the_libero_10_recipe_covers_only_its_pick_and_place_tasks(recipe: types.ModuleType) -> None:
    assert recipe.SUITES["libero_10"] == ["libero_10/0", "libero_10/1", "libero_10/4", "libero_10/5",
                                          "libero_10/6", "libero_10/7"]  # fmt: skip
    assert set(recipe.SUITES) == {"libero_object", "libero_spatial", "libero_10", "lift", "stack"}
