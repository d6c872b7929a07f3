"""Policy names -> specs: base names, modifiers, checkpoint lookup and the missing-checkpoint error."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from spr_reference.eval.policies import PolicyUnavailableError, resolve_policy


@pytest.fixture
def ckpts(tmp_path: Path) -> Path:
    (tmp_path / "lift.safetensors").write_bytes(b"")
    (tmp_path / "lift-baseline.safetensors").write_bytes(b"")
    return tmp_path


@pytest.mark.parametrize(
    ("name", "kind", "file", "mode"),
    [
        ("expert", "expert", None, "instruction"),
        ("expert+no-monitor", "expert", None, None),
        ("spr", "checkpoint", "lift.safetensors", "instruction"),
        ("spr+reverse-replay", "checkpoint", "lift.safetensors", "reverse_replay"),
        ("no-rewind", "checkpoint", "lift.safetensors", None),
        ("baseline", "checkpoint", "lift-baseline.safetensors", None),
        ("baseline+reverse-replay", "checkpoint", "lift-baseline.safetensors", "reverse_replay"),
        ("baseline+monitor", "checkpoint", "lift-baseline.safetensors", "instruction"),
    ],
)
def test_names_resolve(ckpts: Path, name: str, kind: str, file: str | None, mode: str | None) -> None:
    spec = resolve_policy(name, "lift", checkpoints=ckpts)
    assert spec.kind == kind
    assert (spec.checkpoint.name if spec.checkpoint else None) == file
    assert spec.monitor_mode == mode


def test_no_rewind_falls_back_to_the_full_checkpoint_and_says_so(ckpts: Path) -> None:
    spec = resolve_policy("no-rewind", "lift", checkpoints=ckpts)
    assert spec.variant == "full"
    assert "no lift-no_rewind.safetensors found" in spec.resolved
    (ckpts / "lift-no_rewind.safetensors").write_bytes(b"")
    assert resolve_policy("no-rewind", "lift", checkpoints=ckpts).variant == "no_rewind"


def test_missing_checkpoint_names_the_file_and_how_to_make_it(tmp_path: Path) -> None:
    with pytest.raises(PolicyUnavailableError) as info:
        resolve_policy("baseline", "libero_object/3", checkpoints=tmp_path)
    text = str(info.value)
    assert str(tmp_path / "libero_object_3-baseline.safetensors") in text
    assert "spr collect --task libero_object/3" in text
    assert "--variant baseline" in text


def test_a_suite_task_uses_its_own_checkpoint_before_the_suite_model(tmp_path: Path) -> None:
    (tmp_path / "libero_object.safetensors").write_bytes(b"")
    assert resolve_policy("spr", "libero_object/3", checkpoints=tmp_path).checkpoint == (
        tmp_path / "libero_object.safetensors"
    )
    (tmp_path / "libero_object_3.safetensors").write_bytes(b"")
    assert resolve_policy("spr", "libero_object/3", checkpoints=tmp_path).checkpoint == (
        tmp_path / "libero_object_3.safetensors"
    )
    # The suite's full model is the no-rewind fallback too; another suite's model is never used.
    spec = resolve_policy("no-rewind", "libero_object/5", checkpoints=tmp_path)
    assert spec.checkpoint == tmp_path / "libero_object.safetensors" and spec.variant == "full"
    with pytest.raises(PolicyUnavailableError, match=r"libero_spatial_0\.safetensors"):
        resolve_policy("spr", "libero_spatial/0", checkpoints=tmp_path)


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("gpt", "unknown policy 'gpt' in 'gpt'; valid base names: baseline, expert, no-rewind, spr"),
        (
            "spr+fast",
            "unknown policy modifier 'fast' in 'spr+fast'; valid modifiers: home, monitor, no-monitor",
        ),
    ],
)
def test_unknown_names_list_the_valid_ones(ckpts: Path, name: str, message: str) -> None:
    with pytest.raises(PolicyUnavailableError, match=re.escape(message)):
        resolve_policy(name, "lift", checkpoints=ckpts)


def test_monitor_config_carries_the_mode_and_the_preset(ckpts: Path) -> None:
    config = resolve_policy("spr+reverse-replay", "lift", checkpoints=ckpts).monitor_config("sprvla")
    assert config.rewind.mode == "reverse_replay"
    assert config.stagnation.enabled is False  # the sprvla preset
    assert resolve_policy("baseline", "lift", checkpoints=ckpts).build_monitor() is None


def test_a_modifier_may_name_a_preset_or_a_given_monitor_config(ckpts: Path) -> None:
    from progress_monitor import MonitorConfig, ProgressMonitor

    stall = MonitorConfig(detectors=[{"type": "progress_stall", "default": 12}])
    replay = MonitorConfig(rewind={"mode": "reverse_replay"})
    configs = {"stall": stall, "replay": replay}
    spec = resolve_policy("spr+stall", "lift", checkpoints=ckpts, monitor_configs=configs)
    assert (spec.monitor, spec.monitor_mode, spec.config) == ("stall", "instruction", stall)
    assert spec.monitor_config("sprvla") == stall  # the named config wins over the run's preset
    monitor = spec.build_monitor()
    assert isinstance(monitor, ProgressMonitor) and monitor.config == stall
    assert spec.resolved == "full checkpoint lift.safetensors, monitor (rewind), config stall"
    assert spec.to_dict()["monitor"] == "stall"
    # its own rewind mode, unless a later modifier says otherwise
    assert resolve_policy("spr+replay", "lift", checkpoints=ckpts, monitor_configs=configs).monitor_mode == (
        "reverse_replay"
    )
    assert (
        resolve_policy(
            "spr+stall+no-monitor", "lift", checkpoints=ckpts, monitor_configs=configs
        ).build_monitor()
        is None
    )
    assert resolve_policy(
        "baseline+stall", "lift", checkpoints=ckpts, monitor_configs=configs
    ).monitor_mode == ("instruction")
    # presets are configs too
    sprvla = resolve_policy("spr+sprvla", "lift", checkpoints=ckpts)
    assert sprvla.monitor_config() == MonitorConfig.preset("sprvla")
    assert resolve_policy("spr", "lift", checkpoints=ckpts).monitor is None


def test_an_unknown_modifier_lists_the_monitor_configs(ckpts: Path) -> None:
    from progress_monitor import MonitorConfig

    with pytest.raises(
        PolicyUnavailableError,
        match=re.escape(
            "unknown policy modifier 'cal' in 'spr+cal'; valid modifiers: home, monitor, no-monitor, "
            "retry-sample, reverse-replay; monitor configs: mine, paper, sprvla"
        ),
    ):
        resolve_policy("spr+cal", "lift", checkpoints=ckpts, monitor_configs={"mine": MonitorConfig()})


def test_retry_sample_samples_a_monitored_checkpoint_after_its_rewind(ckpts: Path) -> None:
    from progress_monitor import MonitorConfig
    from spr_reference.model.retry import SampledRetry

    stall = MonitorConfig(detectors=[{"type": "progress_stall"}], rewind={"instruction": "go home"})
    spec = resolve_policy(
        "spr+stall+retry-sample", "lift", checkpoints=ckpts, monitor_configs={"stall": stall}
    )
    assert (spec.retry_temperature, spec.monitor, spec.monitor_mode) == (1.0, "stall", "instruction")
    assert spec.resolved == (
        "full checkpoint lift.safetensors, monitor (rewind), config stall, "
        "answers sampled at temperature 1 after the first rewind"
    )
    assert spec.to_dict()["retry_temperature"] == 1.0

    class Bare:
        def reset(self) -> None:
            pass

    bare = Bare()
    wrapped = spec.episode_policy(bare, seed=11)
    assert isinstance(wrapped, SampledRetry) and wrapped.policy is bare
    assert (wrapped.rewind_instruction, wrapped.seed, wrapped.temperature) == ("go home", 11, 1.0)
    # without the modifier the policy plays as it is
    plain = resolve_policy("spr+stall", "lift", checkpoints=ckpts, monitor_configs={"stall": stall})
    assert plain.retry_temperature is None and plain.episode_policy(bare, seed=11) is bare


@pytest.mark.parametrize(
    ("name", "has"),
    [
        ("spr+no-monitor+retry-sample", "no monitor"),
        ("spr+retry-sample+reverse-replay", "monitor (reverse replay)"),
        ("baseline+retry-sample", "no monitor"),
        ("expert+retry-sample", "monitor (rewind) and is the expert"),
    ],
)
def test_retry_sample_without_a_rewinding_checkpoint_policy_is_refused(
    ckpts: Path, name: str, has: str
) -> None:
    message = f"policy {name!r}: +retry-sample needs a checkpoint policy with a monitor in rewind "
    with pytest.raises(PolicyUnavailableError, match=re.escape(message) + ".*" + re.escape(has)):
        resolve_policy(name, "lift", checkpoints=ckpts)


def test_home_drives_a_monitored_checkpoint_home_in_its_env(ckpts: Path) -> None:
    from progress_monitor import MonitorConfig
    from spr_reference.expert.home import HomeRewind
    from spr_reference.model.retry import SampledRetry

    stall = MonitorConfig(detectors=[{"type": "progress_stall"}], rewind={"instruction": "go home"})
    spec = resolve_policy("spr+stall+home", "lift", checkpoints=ckpts, monitor_configs={"stall": stall})
    assert (spec.home_rewind, spec.retry_temperature, spec.monitor_mode) == (True, None, "instruction")
    assert spec.resolved == (
        "full checkpoint lift.safetensors, monitor (rewind), config stall, "
        "rewinds driven to the start pose by a pose controller"
    )
    assert spec.to_dict()["home_rewind"] is True

    class Bare:
        def reset(self) -> None:
            pass

    bare, env = Bare(), object()
    wrapped = spec.episode_policy(bare, seed=3, env=env)
    assert isinstance(wrapped, HomeRewind) and wrapped.policy is bare and wrapped.env is env
    assert wrapped.rewind_instruction == "go home"
    message = "policy 'spr+stall+home': +home drives the arm in its env"
    with pytest.raises(ValueError, match=re.escape(message)):
        spec.episode_policy(bare, seed=3)
    # with +retry-sample too: the sampled retry inside, the controller outside
    both = resolve_policy(
        "spr+stall+retry-sample+home", "lift", checkpoints=ckpts, monitor_configs={"stall": stall}
    ).episode_policy(bare, seed=3, env=env)
    assert isinstance(both, HomeRewind) and isinstance(both.policy, SampledRetry)
    plain = resolve_policy("spr+stall", "lift", checkpoints=ckpts, monitor_configs={"stall": stall})
    assert plain.home_rewind is False


@pytest.mark.parametrize(
    ("name", "has"),
    [
        ("spr+no-monitor+home", "no monitor"),
        ("spr+home+reverse-replay", "monitor (reverse replay)"),
        ("baseline+home", "no monitor"),
        ("expert+home", "monitor (rewind) and is the expert"),
    ],
)
def test_home_without_a_rewinding_checkpoint_policy_is_refused(ckpts: Path, name: str, has: str) -> None:
    message = f"policy {name!r}: +home needs a checkpoint policy with a monitor in rewind "
    with pytest.raises(PolicyUnavailableError, match=re.escape(message) + ".*" + re.escape(has)):
        resolve_policy(name, "lift", checkpoints=ckpts)


def test_monitor_config_items_are_parsed_with_names(tmp_path: Path) -> None:
    from progress_monitor import MonitorConfig
    from spr_reference.eval.cli import parse_monitor_configs

    cfg = MonitorConfig(detectors=[{"type": "progress_stall"}])
    (tmp_path / "calibrated.json").write_text(cfg.model_dump_json())
    got = parse_monitor_configs(
        [f"cal={tmp_path / 'calibrated.json'}", str(tmp_path / "calibrated.json"), "preset:sprvla"]
    )
    assert got == {"cal": cfg, "calibrated": cfg, "sprvla": MonitorConfig.preset("sprvla")}


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("a+b=x.json", "--monitor-config 'a+b=x.json': the name 'a+b' must be letters, digits"),
        (
            "no-monitor=x.json",
            "the name 'no-monitor' must be letters, digits, '_', '.' or '-' and not a policy",
        ),
        ("x=missing.json", "--monitor-config 'x=missing.json': path: cannot read config file"),
        ("retry-sample=x.json", "the name 'retry-sample' must be letters, digits, '_', '.' or '-' and not a"),
    ],
)
def test_bad_monitor_config_items_are_named(item: str, message: str) -> None:
    from spr_reference.eval.cli import parse_monitor_configs

    with pytest.raises(ValueError, match=re.escape(message)):
        parse_monitor_configs([item])
    with pytest.raises(ValueError, match=re.escape("the name 'sprvla' is given twice")):
        parse_monitor_configs(["preset:sprvla", "sprvla=preset:sprvla"])
