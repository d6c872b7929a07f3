"""``MonitorConfig``: the whole monitor's settings, validated, frozen and JSON round-trippable."""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Final, Literal

from pydantic import Field, SerializeAsAny, field_validator, model_validator

from progress_monitor._config_base import _Config, validate_nested
from progress_monitor._errors import ConfigError
from progress_monitor._recovery import GripperReplay
from progress_monitor._rewind import REWIND_INSTRUCTION
from progress_monitor.detectors._count_regression import CountRegressionConfig
from progress_monitor.detectors._spec import DetectorConfig
from progress_monitor.detectors._stagnation import TrajectoryStagnationConfig

__all__ = [
    "PRESETS",
    "CountRegressionConfig",
    "DetectorConfig",
    "MonitorConfig",
    "RewindConfig",
    "TrajectoryStagnationConfig",
]

_LEGACY: dict[str, type[DetectorConfig]] = {
    "count": CountRegressionConfig,
    "stagnation": TrajectoryStagnationConfig,
}
"""The sections of the first config format: ``count`` and ``stagnation``, one detector each."""


class RewindConfig(_Config):
    """How the monitor recovers once an anomaly fires.

    ``mode="instruction"`` swaps the instruction for ``instruction`` during ``steps`` queries (SPR).
    ``mode="reverse_replay"`` hands back the recent actions reversed and negated instead
    (:class:`~progress_monitor.ReverseReplay`), for policies never trained to rewind.

    ``until`` says when an instruction rewind ends: ``"steps"`` (the paper) after exactly ``steps``
    queries; ``"home"`` at the first answer under the rewind instruction whose planned trajectory
    starts within ``home_radius`` pixels of where the episode's first planned trajectory started
    (:class:`~progress_monitor.ReturnHome`), and after ``steps`` queries at the latest.

    Example:
        >>> RewindConfig(until="home", steps=8).home_radius
        12.0
    """

    enabled: bool = True
    mode: Literal["instruction", "reverse_replay"] = "instruction"
    instruction: str = Field(REWIND_INSTRUCTION, min_length=1)
    steps: int = Field(3, ge=1, le=1000, description="model queries a rewind lasts")
    cooldown: int = Field(0, ge=0, description="queries after a rewind before another may start")
    max_rewinds: int | None = Field(None, ge=0, description="rewinds per episode; None = no limit")
    replay_horizon: int = Field(24, ge=1, description="actions undone by reverse_replay")
    replay_gripper: GripperReplay = "hold"
    until: Literal["steps", "home"] = Field(
        "steps", description="steps: a rewind lasts exactly steps queries; home: until back home (<= steps)"
    )
    home_radius: float = Field(12.0, gt=0, allow_inf_nan=False, description="pixels that count as home")

    @model_validator(mode="after")
    def _until_needs_instruction(self) -> RewindConfig:
        if self.until != "steps" and self.mode != "instruction":
            why = "needs mode='instruction' (a reverse replay has no rewind queries)"
            raise ConfigError("rewind.until", self.until, why)
        return self

    @field_validator("instruction")
    @classmethod
    def _not_blank(cls, value: str) -> str:
        if not value.strip():  # what RewindScheduler refuses
            raise ValueError("must not be blank")
        return value


def _detector_config(data: Any, where: str) -> DetectorConfig:
    from progress_monitor.detectors._registry import DETECTORS, detector_type

    if isinstance(data, DetectorConfig):
        return data
    if not isinstance(data, Mapping):
        raise ConfigError(where, data, "a detector must be an object with a 'type'")
    if "type" not in data:
        raise ConfigError(f"{where}.type", None, f"missing; valid names: {', '.join(sorted(DETECTORS))}")
    try:
        cls = detector_type(data["type"])
    except KeyError as err:
        raise ConfigError(f"{where}.type", data["type"], str(err).split("; ", 1)[1]) from None
    config: DetectorConfig = validate_nested(cls, data, where)
    return config


class MonitorConfig(_Config):
    """Everything a :class:`~progress_monitor.ProgressMonitor` needs. Frozen; JSON round-trips.

    ``detectors`` lists the detectors, each an object whose ``type`` names a registered detector
    (:data:`progress_monitor.detectors.DETECTORS`) and whose other keys are its settings;
    the monitor combines them with ``combine``. The first config format, with a ``count`` and a
    ``stagnation`` section, is still read: it means ``detectors = [count, stagnation]`` (either
    section defaulting), and :attr:`count` / :attr:`stagnation` still read those detectors.

    Example:
        >>> cfg = MonitorConfig(stagnation={"tolerance": 2})
        >>> MonitorConfig.model_validate_json(cfg.model_dump_json()) == cfg
        True
        >>> [d.type for d in cfg.detectors]
        ['count_regression', 'trajectory_stagnation']
        >>> MonitorConfig.preset("sprvla").stagnation.enabled
        False
        >>> stall = MonitorConfig(detectors=[{"type": "progress_stall", "thresholds": {"1": 20}}])
        >>> stall.detectors[0].thresholds, stall.count.enabled
        ({1: 20}, False)
    """

    detectors: tuple[SerializeAsAny[DetectorConfig], ...] = (
        CountRegressionConfig(),
        TrajectoryStagnationConfig(),
    )
    rewind: RewindConfig = RewindConfig()
    combine: Literal["any", "all"] = "any"
    parse: Literal["strict", "lenient"] = Field(
        "lenient", description="lenient reads what it can of a flawed answer; strict skips it"
    )

    @model_validator(mode="before")
    @classmethod
    def _legacy_sections(cls, data: Any) -> Any:
        if not isinstance(data, Mapping) or not any(k in data for k in _LEGACY):
            return data
        data = dict(data)
        if "detectors" in data:
            key = next(k for k in _LEGACY if k in data)
            raise ConfigError(
                key, data[key], "give the detectors as a 'detectors' list or as count/stagnation, not both"
            )
        data["detectors"] = tuple(
            validate_nested(section, data.pop(key) if key in data else {}, key)
            for key, section in _LEGACY.items()
        )
        return data

    @field_validator("detectors", mode="before")
    @classmethod
    def _registered(cls, value: Any) -> Any:
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            return value
        return tuple(_detector_config(entry, f"detectors.{i}") for i, entry in enumerate(value))

    @model_validator(mode="after")
    def _unique_names(self) -> MonitorConfig:
        names = [d.detector_name for d in self.detectors]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"detector names must be unique, {twice[0]!r} appears twice: give each a name")
        return self

    @property
    def count(self) -> CountRegressionConfig:
        """The first count-regression detector (a disabled default if there is none)."""
        return next(
            (d for d in self.detectors if isinstance(d, CountRegressionConfig)),
            CountRegressionConfig(enabled=False),
        )

    @property
    def stagnation(self) -> TrajectoryStagnationConfig:
        """The first trajectory-stagnation detector (a disabled default if there is none)."""
        return next(
            (d for d in self.detectors if isinstance(d, TrajectoryStagnationConfig)),
            TrajectoryStagnationConfig(enabled=False),
        )

    def detector(self, name: str) -> DetectorConfig:
        """The detector called ``name`` (its ``name``, else its type).

        Raises:
            KeyError: no detector has that name; the message lists the names.
        """
        for entry in self.detectors:
            if entry.detector_name == name:
                return entry
        names = ", ".join(d.detector_name for d in self.detectors) or "none"
        raise KeyError(f"no detector named {name!r}; detectors: {names}")

    def with_detectors(self, detectors: Any) -> MonitorConfig:
        """A copy with another detector list (configs or their dicts); everything else kept."""
        return MonitorConfig.model_validate(  # type: ignore[no-any-return]
            {**self.model_dump(exclude={"detectors"}), "detectors": list(detectors)}
        )

    @classmethod
    def preset(cls, name: str) -> MonitorConfig:
        """The config of a named preset: the one way to get one (names in :data:`progress_monitor.PRESETS`).

        Raises:
            ConfigError: no preset has that name; the message lists the valid names.

        Example:
            >>> MonitorConfig.preset("sprvla").stagnation.enabled
            False
        """
        try:
            factory = PRESETS[name]
        except (KeyError, TypeError):
            raise ConfigError(
                "preset", name, f"unknown preset; valid names: {', '.join(sorted(PRESETS))}"
            ) from None
        return factory()

    @classmethod
    def from_file(cls, path: str | Path) -> MonitorConfig:
        """Read a config from a JSON file.

        ``"preset:NAME"`` still gives the preset, with a :class:`DeprecationWarning`: use
        :meth:`preset` (command lines keep the ``preset:NAME`` spelling, see
        :func:`progress_monitor.cli.config_argument`).
        """
        text = str(path)
        if text.startswith("preset:"):
            warnings.warn(
                'MonitorConfig.from_file("preset:NAME") is deprecated; use MonitorConfig.preset(NAME)',
                DeprecationWarning,
                stacklevel=2,
            )
            return cls.preset(text.removeprefix("preset:"))
        try:
            raw = Path(path).read_bytes()
        except OSError as err:
            raise ConfigError("path", text, f"cannot read config file: {err.strerror}") from None
        try:
            data = json.loads(raw.decode("utf-8"))
        except UnicodeDecodeError as err:
            detail = (
                f"the config file is not valid UTF-8 (byte {err.start}: {raw[err.start : err.start + 1]!r})"
            )
            raise ConfigError("path", text, detail) from None
        except (ValueError, RecursionError) as err:  # JSONDecodeError, too many digits, too deep
            where = (
                f" at line {err.lineno} column {err.colno}" if isinstance(err, json.JSONDecodeError) else ""
            )
            detail = f"the config file is not valid JSON{where}: {getattr(err, 'msg', err)}"
            raise ConfigError("path", text, detail) from None
        if not isinstance(data, dict):
            kind = type(data).__name__
            raise ConfigError("path", text, f"the config file must hold a JSON object, actual type: {kind}")
        return cls.model_validate(data)  # type: ignore[no-any-return]


def _paper() -> MonitorConfig:
    """The SPR paper: count window 4 and trajectory window 8 (exact), rewind for 3 queries."""
    return MonitorConfig(
        detectors=(
            CountRegressionConfig(window=4, confirm=2, rise=1, drop=None),
            TrajectoryStagnationConfig(window=8, tolerance=0.0),
        ),
        rewind=RewindConfig(steps=3),
        combine="any",
        parse="lenient",
    )


def _sprvla() -> MonitorConfig:
    """The public SPR evaluation code: counts only (rise by 1 or collapse by 2, confirmed against
    the 3rd and 4th newest readings), no stagnation check, unparseable queries skipped. Each field
    is read on its own, as the public parser does: a flawed trajectory leaves the count readable."""
    return MonitorConfig(
        detectors=(
            CountRegressionConfig(window=4, confirm=2, rise=1, drop=2, on_missing="skip"),
            TrajectoryStagnationConfig(enabled=False),
        ),
        rewind=RewindConfig(steps=3, cooldown=0, max_rewinds=None),
        combine="any",
        parse="lenient",
    )


PRESETS: Final[dict[str, Callable[[], MonitorConfig]]] = {"paper": _paper, "sprvla": _sprvla}
"""Preset name -> factory. ``paper`` follows the method as published; ``sprvla`` reproduces the
released evaluation loop's rules exactly."""
