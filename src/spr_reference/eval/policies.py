"""Named policy specs for the evaluation, resolved to factories.

A policy name is a base name and optional ``+`` modifiers:

==============  ===========================================================================
base name       what runs
==============  ===========================================================================
``expert``      the scripted SPR expert (privileged state), with the monitor (rewind)
``spr``         the full SPR checkpoint ``<task>.safetensors``, with the monitor (rewind)
``no-rewind``   a checkpoint trained without rewind data, ``<task>-no_rewind.safetensors``,
                without the monitor; when that file does not exist, the *full* checkpoint
                without the monitor (``resolved`` in the results says which was used)
``baseline``    the MolmoAct-style baseline checkpoint ``<task>-baseline.safetensors``,
                without the monitor
==============  ===========================================================================

Modifiers: ``+monitor`` (monitor in rewind mode), ``+no-monitor``, ``+reverse-replay`` (monitor
in ``reverse_replay`` mode: the model-free recovery for policies never trained to rewind).
For example ``baseline+reverse-replay`` or ``expert+no-monitor``. ``+retry-sample`` changes the
policy, not the monitor: a checkpoint policy that answers greedily until its first rewind and
samples its answers (temperature 1, seeded with the episode's seed) from then on
(:class:`~spr_reference.model.retry.SampledRetry`), so the retry does not replay the plan that
failed; it needs a monitor in rewind mode (``spr+cal_stall+retry-sample``). ``+home`` changes how
the arm goes back: the policy answers every query as before, but under the rewind instruction its
chunk is replaced by a pose controller's that drives the arm to its start pose, position and turn
(:class:`~spr_reference.expert.home.HomeRewind`); it also needs a checkpoint policy with a monitor
in rewind mode (``spr+cal_app+home``).

A modifier may also name a **monitor config**: a preset (``+paper``, ``+sprvla``) or a config given
to ``spr eval --monitor-config NAME=cfg.json`` (any :class:`~progress_monitor.MonitorConfig` JSON,
e.g. the output of ``progress-monitor calibrate``): ``spr+calibrated`` runs the full checkpoint
with that config, in its own rewind mode (a later ``+reverse-replay`` or ``+no-monitor`` still
overrides the mode). Without one, a monitored policy uses ``--preset`` (default ``paper``). The
config's name is part of the policy name, so its episodes are recorded apart.

Checkpoints are looked up in a folder (default: the package's shipped checkpoints,
``spr_reference/model/checkpoints/``). For a task of a suite (``libero_object/3``) the task's own
file ``libero_object_3[-<variant>].safetensors`` is used when it exists, else the suite's
multi-task model ``libero_object[-<variant>].safetensors``. A missing one raises
:class:`PolicyUnavailableError`, whose message names the file and the commands that make it.

Example:
    >>> spec = resolve_policy("baseline+reverse-replay", "lift")  # the shipped lift-baseline
    >>> spec.monitor_mode, spec.kind
    ('reverse_replay', 'checkpoint')
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal

from progress_monitor import PRESETS, MonitorConfig, ProgressMonitor, RewindConfig
from spr_reference.model.checkpoint_files import checkpoint_filename, find_checkpoint

__all__ = [
    "BASE_POLICIES",
    "HOME_MODIFIER",
    "MODIFIERS",
    "RETRY_MODIFIERS",
    "PolicySpec",
    "PolicyUnavailableError",
    "default_checkpoint_dir",
    "resolve_policy",
]

MonitorMode = Literal["instruction", "reverse_replay"]

BASE_POLICIES: Final[dict[str, tuple[str | None, MonitorMode | None]]] = {
    "expert": (None, "instruction"),
    "spr": ("full", "instruction"),
    "no-rewind": ("no_rewind", None),
    "baseline": ("baseline", None),
}
"""Base name -> (checkpoint variant or ``None`` for the expert, default monitor mode)."""

MODIFIERS: Final[dict[str, MonitorMode | None]] = {
    "monitor": "instruction",
    "no-monitor": None,
    "reverse-replay": "reverse_replay",
}
"""``+modifier`` -> the monitor mode it sets (``None``: no monitor)."""

RETRY_MODIFIERS: Final[dict[str, float]] = {"retry-sample": 1.0}
"""``+modifier`` -> the temperature the policy's answers take after the first rewind."""

HOME_MODIFIER: Final = "home"
"""``+home``: rewinds driven to the start pose by a pose controller
(:class:`~spr_reference.expert.home.HomeRewind`)."""


class PolicyUnavailableError(LookupError):
    """A policy cannot be built: unknown name, or a missing checkpoint (the message says how to make it)."""

    def __str__(self) -> str:  # LookupError would repr() the message
        return str(self.args[0])


def default_checkpoint_dir() -> Path:
    """The folder of the checkpoints shipped in the package."""
    return Path(__file__).resolve().parent.parent / "model" / "checkpoints"


def _training_recipe(task: str, variant: str, path: Path) -> str:
    safe = task.replace("/", "_")
    return (
        f"make it with: spr collect --task {task} --episodes 40 --image-size 128 --out demos/{safe}.hdf5 && "
        f"spr curate demos/{safe}.hdf5 records/{safe} && "
        f"spr train --data records/{safe} --config src/spr_reference/model/configs/lift.json "
        f"--variant {variant} --out runs/{safe}-{variant} && "
        f"cp runs/{safe}-{variant}/model.safetensors {path} "
        f"(or pass --checkpoints DIR holding it; see docs/model.md)"
    )


@dataclass(frozen=True)
class PolicySpec:
    """A resolved policy: what to build and how to monitor it.

    Attributes:
        name: the name asked for (``"spr"``, ``"baseline+reverse-replay"``...).
        task: the task it runs on.
        kind: ``"expert"`` or ``"checkpoint"``.
        checkpoint: the checkpoint file (``None`` for the expert).
        variant: the training variant the checkpoint should have (``full``, ``no_rewind``, ``baseline``).
        monitor_mode: ``"instruction"`` (SPR rewind), ``"reverse_replay"`` or ``None`` (no monitor).
        resolved: a human-readable line saying what was actually used.
        monitor: the named monitor config the name asked for (``None``: the run's preset).
        config: that config (``None``: the run's preset).
        retry_temperature: the temperature of the answers after the first rewind (``None``:
            greedy throughout; see ``+retry-sample``).
        home_rewind: rewind chunks come from the pose controller of ``+home``.
    """

    name: str
    task: str
    kind: Literal["expert", "checkpoint"]
    checkpoint: Path | None
    variant: str | None
    monitor_mode: MonitorMode | None
    resolved: str
    monitor: str | None = None
    config: MonitorConfig | None = None
    retry_temperature: float | None = None
    home_rewind: bool = False

    @property
    def model_key(self) -> str:
        """Identifies the underlying policy (same key = same actions given the same observations)."""
        return "expert" if self.checkpoint is None else str(self.checkpoint)

    def build_policy(self, env: Any, *, chunk: int = 8) -> Any:
        """Build the policy for ``env`` (the expert needs it; a checkpoint loads with one torch thread)."""
        if self.kind == "expert":
            from spr_reference.expert import ExpertConfig, ScriptedExpert

            return ScriptedExpert(env, ExpertConfig(chunk_size=chunk))
        from spr_reference.model import SPRPolicy

        return SPRPolicy.from_checkpoint(self.checkpoint, threads=1)

    def episode_policy(self, policy: Any, *, seed: int, preset: str = "paper", env: Any = None) -> Any:
        """``policy`` as one episode with ``seed`` in ``env`` plays it: wrapped in
        :class:`~spr_reference.model.retry.SampledRetry` for ``+retry-sample`` and in
        :class:`~spr_reference.expert.home.HomeRewind` for ``+home`` (which needs ``env``), else itself.

        Raises:
            ValueError: ``+home`` without an ``env``.
        """
        if self.retry_temperature is None and not self.home_rewind:
            return policy
        config = self.monitor_config(preset)
        assert config is not None  # resolve_policy refuses these without a rewinding monitor
        if self.retry_temperature is not None:
            from spr_reference.model.retry import SampledRetry

            policy = SampledRetry(
                policy,
                rewind_instruction=config.rewind.instruction,
                temperature=self.retry_temperature,
                seed=seed,
            )
        if self.home_rewind:
            if env is None:
                raise ValueError(f"policy {self.name!r}: +home drives the arm in its env; pass env=")
            from spr_reference.expert.home import HomeRewind

            policy = HomeRewind(policy, env, rewind_instruction=config.rewind.instruction)
        return policy

    def monitor_config(self, preset: str = "paper") -> MonitorConfig | None:
        """The monitor config (the named config, else ``preset``, with this spec's rewind mode), or
        ``None`` without a monitor."""
        if self.monitor_mode is None:
            return None
        base = self.config if self.config is not None else MonitorConfig.preset(preset)
        rewind = RewindConfig.model_validate({**base.rewind.model_dump(), "mode": self.monitor_mode})
        config: MonitorConfig = MonitorConfig.model_validate(
            {**base.model_dump(), "rewind": rewind.model_dump()}
        )
        return config

    def build_monitor(self, preset: str = "paper") -> ProgressMonitor | None:
        """A fresh monitor, or ``None``."""
        config = self.monitor_config(preset)
        return None if config is None else ProgressMonitor(config)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {
            "name": self.name,
            "task": self.task,
            "kind": self.kind,
            "checkpoint": None if self.checkpoint is None else str(self.checkpoint),
            "variant": self.variant,
            "monitor_mode": self.monitor_mode,
            "resolved": self.resolved,
            "monitor": self.monitor,
            "retry_temperature": self.retry_temperature,
            "home_rewind": self.home_rewind,
        }


def resolve_policy(
    name: str,
    task: str,
    *,
    checkpoints: str | Path | None = None,
    monitor_configs: Mapping[str, MonitorConfig] | None = None,
) -> PolicySpec:
    """Resolve a policy name for ``task``.

    Args:
        name: ``<base>[+<modifier>...]`` (see the module docstring).
        task: the task name (``lift``, ``libero_object/3``...); checkpoints are per task.
        checkpoints: the folder holding ``<task>[-<variant>].safetensors`` (default: shipped ones).
        monitor_configs: named monitor configs a modifier may name (besides the presets).

    Raises:
        PolicyUnavailableError: unknown base name or modifier (the message lists the valid
            ones), or the checkpoint is missing (the message names the file and how to make it).
    """
    base, *mods = name.strip().split("+")
    if base not in BASE_POLICIES:
        raise PolicyUnavailableError(
            f"unknown policy {base!r} in {name!r}; valid base names: {', '.join(sorted(BASE_POLICIES))}"
        )
    variant, mode = BASE_POLICIES[base]
    named: dict[str, MonitorConfig] = {
        **{p: MonitorConfig.preset(p) for p in PRESETS},
        **(monitor_configs or {}),
    }
    chosen: str | None = None
    retry: float | None = None
    home = False
    for mod in mods:
        if mod in MODIFIERS:
            mode = MODIFIERS[mod]
        elif mod in RETRY_MODIFIERS:
            retry = RETRY_MODIFIERS[mod]
        elif mod == HOME_MODIFIER:
            home = True
        elif mod in named:
            chosen, mode = mod, named[mod].rewind.mode
        else:
            raise PolicyUnavailableError(
                f"unknown policy modifier {mod!r} in {name!r}; "
                f"valid modifiers: {', '.join(sorted({*MODIFIERS, *RETRY_MODIFIERS, HOME_MODIFIER}))}; "
                f"monitor configs: {', '.join(sorted(named))}"
            )
    monitor = {
        "instruction": "monitor (rewind)",
        "reverse_replay": "monitor (reverse replay)",
        None: "no monitor",
    }[mode]
    if mode is not None and chosen is not None:
        monitor += f", config {chosen}"
    if retry is not None:
        if mode != "instruction" or variant is None:
            raise PolicyUnavailableError(
                f"policy {name!r}: +retry-sample needs a checkpoint policy with a monitor in rewind "
                f"(instruction) mode; this one has {monitor}"
                + (" and is the expert" if variant is None else "")
            )
        monitor += f", answers sampled at temperature {retry:g} after the first rewind"
    if home:
        if mode != "instruction" or variant is None:
            raise PolicyUnavailableError(
                f"policy {name!r}: +home needs a checkpoint policy with a monitor in rewind "
                f"(instruction) mode; this one has {monitor}"
                + (" and is the expert" if variant is None else "")
            )
        monitor += ", rewinds driven to the start pose by a pose controller"
    config = None if chosen is None else named[chosen]
    extra = {"monitor": chosen, "config": config, "retry_temperature": retry, "home_rewind": home}
    if variant is None:
        return PolicySpec(name, task, "expert", None, None, mode, f"scripted expert, {monitor}", **extra)
    folder = Path(checkpoints) if checkpoints is not None else default_checkpoint_dir()
    path = find_checkpoint(folder, task, variant)
    if path.is_file():
        return PolicySpec(
            name,
            task,
            "checkpoint",
            path,
            variant,
            mode,
            f"{variant} checkpoint {path.name}, {monitor}",
            **extra,
        )
    if variant == "no_rewind":
        full = find_checkpoint(folder, task, "full")
        if full.is_file():
            return PolicySpec(
                name,
                task,
                "checkpoint",
                full,
                "full",
                mode,
                f"full checkpoint {full.name} (no {path.name} found), {monitor}",
                **extra,
            )
    fallback = f" (nor {checkpoint_filename(task)} to fall back on)" if variant == "no_rewind" else ""
    raise PolicyUnavailableError(
        f"policy {name!r} on task {task!r} needs the {variant} checkpoint {path}, "
        f"which does not exist{fallback}; " + _training_recipe(task, variant, path)
    )
