"""``MonitorConfig``: the whole monitor's settings, validated, frozen and JSON round-trippable."""

from __future__ import annotations

import contextvars
import math
from pathlib import Path
from typing import Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from progress_monitor.detectors.base import MissingPolicy
from progress_monitor.errors import ConfigError
from progress_monitor.recovery import GripperReplay
from progress_monitor.rewind import REWIND_INSTRUCTION

__all__ = [
    "CountRegressionConfig",
    "MonitorConfig",
    "RewindConfig",
    "TrajectoryStagnationConfig",
]


_NESTING: contextvars.ContextVar[int] = contextvars.ContextVar("config_nesting", default=0)


def _as_config_error(err: ValidationError) -> ConfigError:
    first = err.errors()[0]
    field = ".".join(str(part) for part in first["loc"]) or "config"
    detail = first["msg"]
    more = len(err.errors()) - 1
    if more:
        detail += f" (and {more} more problem{'s' if more > 1 else ''})"
    return ConfigError(field, first.get("input"), detail)


class _Config(BaseModel):
    """Frozen, strict-keys pydantic model whose validation errors are :class:`ConfigError`."""

    model_config: ClassVar[ConfigDict] = ConfigDict(
        frozen=True, extra="forbid", strict=False, validate_default=True
    )

    def __init__(self, **data: Any) -> None:
        # Nested configs are built through __init__ too: only the outermost call translates errors.
        token = _NESTING.set(_NESTING.get() + 1)
        try:
            super().__init__(**data)
        except ValidationError as err:
            if _NESTING.get() > 1:
                raise
            raise _as_config_error(err) from None
        finally:
            _NESTING.reset(token)

    @classmethod
    def model_validate(cls, obj: Any, **kwargs: Any) -> Any:
        try:
            return super().model_validate(obj, **kwargs)
        except ValidationError as err:
            raise _as_config_error(err) from None

    @classmethod
    def model_validate_json(cls, json_data: str | bytes | bytearray, **kwargs: Any) -> Any:
        try:
            return super().model_validate_json(json_data, **kwargs)
        except ValidationError as err:
            raise _as_config_error(err) from None


class CountRegressionConfig(_Config):
    """Settings of :class:`~progress_monitor.CountRegression` (see its docs for the rule)."""

    enabled: bool = True
    window: int = Field(4, ge=2, le=1000, description="counts kept")
    confirm: int = Field(2, ge=1, description="recent readings that must all show the change")
    rise: int = Field(1, ge=1, description="increase that counts as a regression")
    drop: int | None = Field(None, ge=1, description="decrease that also fires; None to ignore")
    on_missing: MissingPolicy = "skip"

    @model_validator(mode="after")
    def _window_holds_confirm(self) -> CountRegressionConfig:
        if self.window < self.confirm + 1:
            raise ValueError(f"window ({self.window}) must be >= confirm + 1 ({self.confirm + 1})")
        return self


class TrajectoryStagnationConfig(_Config):
    """Settings of :class:`~progress_monitor.TrajectoryStagnation`."""

    enabled: bool = True
    window: int = Field(8, ge=2, le=1000, description="trajectories that must agree")
    tolerance: float = Field(0.0, ge=0.0, description="pixels still counted as unchanged")
    on_missing: MissingPolicy = "skip"

    @field_validator("tolerance")
    @classmethod
    def _finite(cls, value: float) -> float:
        if not math.isfinite(value):
            raise ValueError("tolerance must be finite")
        return value


class RewindConfig(_Config):
    """How the monitor recovers once an anomaly fires.

    ``mode="instruction"`` swaps the instruction for ``instruction`` during ``steps`` queries (SPR).
    ``mode="reverse_replay"`` hands back the recent actions reversed and negated instead
    (:class:`~progress_monitor.ReverseReplay`), for policies never trained to rewind.
    """

    enabled: bool = True
    mode: Literal["instruction", "reverse_replay"] = "instruction"
    instruction: str = Field(REWIND_INSTRUCTION, min_length=1)
    steps: int = Field(3, ge=1, le=1000, description="model queries a rewind lasts")
    cooldown: int = Field(0, ge=0, description="queries after a rewind before another may start")
    max_rewinds: int | None = Field(None, ge=0, description="rewinds per episode; None = no limit")
    replay_horizon: int = Field(24, ge=1, description="actions undone by reverse_replay")
    replay_gripper: GripperReplay = "hold"


class MonitorConfig(_Config):
    """Everything a :class:`~progress_monitor.ProgressMonitor` needs. Frozen; JSON round-trips.

    Example:
        >>> cfg = MonitorConfig(stagnation={"tolerance": 2})
        >>> MonitorConfig.model_validate_json(cfg.model_dump_json()) == cfg
        True
        >>> MonitorConfig.preset("sprvla").stagnation.enabled
        False
    """

    count: CountRegressionConfig = CountRegressionConfig()
    stagnation: TrajectoryStagnationConfig = TrajectoryStagnationConfig()
    rewind: RewindConfig = RewindConfig()
    combine: Literal["any", "all"] = "any"
    parse: Literal["strict", "lenient"] = Field(
        "lenient", description="lenient reads what it can of a flawed answer; strict skips it"
    )

    @classmethod
    def preset(cls, name: str) -> MonitorConfig:
        """A named preset (see :data:`progress_monitor.presets.PRESETS`)."""
        from progress_monitor.presets import preset_config

        return preset_config(name)

    @classmethod
    def from_file(cls, path: str | Path) -> MonitorConfig:
        """Read a config from a JSON file, or a preset name given as ``preset:NAME``."""
        text = str(path)
        if text.startswith("preset:"):
            return cls.preset(text.removeprefix("preset:"))
        try:
            data = Path(path).read_text(encoding="utf-8")
        except OSError as err:
            raise ConfigError("path", text, f"cannot read config file: {err.strerror}") from None
        return cls.model_validate_json(data)  # type: ignore[no-any-return]
