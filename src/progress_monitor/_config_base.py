"""The base of every settings model: frozen, strict keys, errors raised as :class:`ConfigError`."""

from __future__ import annotations

import contextvars
from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, ValidationError

from progress_monitor._errors import ConfigError

__all__ = ["NestedConfigError", "_Config", "as_config_error", "validate_nested"]


_NESTING: contextvars.ContextVar[int] = contextvars.ContextVar("config_nesting", default=0)


class NestedConfigError(ValueError):
    """Raised inside a validator when a section validated on its own failed.

    Carries the section's dotted path and the inner error, so that the :class:`ConfigError` names
    the inner field (``count.window``) rather than the validator (``detectors``).
    """

    def __init__(self, prefix: str, error: ValidationError) -> None:
        super().__init__(str(error))
        self.prefix = prefix
        self.error = error


def _first(err: ValidationError) -> tuple[str, Any, str, int]:
    """The first problem of ``err`` as (field, value, detail, number of problems), unwrapping nesting."""
    first = err.errors()[0]
    nested = (first.get("ctx") or {}).get("error")
    if isinstance(nested, NestedConfigError):
        field, value, detail, count = _first(nested.error)
        path = ".".join(p for p in (nested.prefix, "" if field == "config" else field) if p)
        return path or "config", value, detail, count + len(err.errors()) - 1
    if isinstance(nested, ConfigError):  # raised by a validator that names the field itself
        return nested.field, nested.value, nested.detail, len(err.errors())
    field = ".".join(str(part) for part in first["loc"]) or "config"
    return field, first.get("input"), first["msg"], len(err.errors())


def as_config_error(err: ValidationError) -> ConfigError:
    """The :class:`ConfigError` naming the first problem of ``err`` (and how many more there are)."""
    field, value, detail, count = _first(err)
    more = count - 1
    if more:
        detail += f" (and {more} more problem{'s' if more > 1 else ''})"
    return ConfigError(field, value, detail)


def validate_nested(model: type[BaseModel], data: Any, prefix: str) -> Any:
    """Validate ``data`` as ``model`` inside another model's validator (errors keep their path)."""
    if isinstance(data, model):
        return data
    token = _NESTING.set(_NESTING.get() + 2)  # a custom __init__ inside must re-raise, not translate
    try:
        return BaseModel.model_validate.__func__(model, data)  # type: ignore[attr-defined]
    except ValidationError as err:
        raise NestedConfigError(prefix, err) from None
    finally:
        _NESTING.reset(token)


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
            raise as_config_error(err) from None
        finally:
            _NESTING.reset(token)

    @classmethod
    def model_validate(cls, obj: Any, **kwargs: Any) -> Any:
        token = _NESTING.set(_NESTING.get() + 1)  # nested configs' __init__ leave the error to us
        try:
            return super().model_validate(obj, **kwargs)
        except ValidationError as err:
            raise as_config_error(err) from None
        finally:
            _NESTING.reset(token)

    @classmethod
    def model_validate_json(cls, json_data: str | bytes | bytearray, **kwargs: Any) -> Any:
        token = _NESTING.set(_NESTING.get() + 1)
        try:
            return super().model_validate_json(json_data, **kwargs)
        except ValidationError as err:
            raise as_config_error(err) from None
        finally:
            _NESTING.reset(token)
