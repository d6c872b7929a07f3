"""The exception hierarchy: every error the core raises derives from :class:`ProgressMonitorError`."""

from __future__ import annotations

__all__ = ["ConfigError", "PlanError", "PlanParseError", "ProgressMonitorError", "StateError"]

_SNIPPET_RADIUS = 24


class ProgressMonitorError(Exception):
    """Base class of every error raised by ``progress_monitor``."""


class PlanError(ProgressMonitorError, ValueError):
    """A plan value is invalid (a point out of range, a NaN action, a bad description...)."""


class PlanParseError(PlanError):
    """A model answer could not be read as a plan.

    Attributes:
        field: the plan field being read (``"count"``, ``"subtasks"``, ``"trajectory"``,
            ``"depth"``, ``"actions"`` or ``"text"`` for the answer as a whole).
        position: character offset in ``text`` where the problem was found.
        text: the full answer text (never modified).
        detail: what was wrong, in words.

    Example:
        >>> from progress_monitor import parse_plan, PlanParseError
        >>> try:
        ...     parse_plan("The number of subtasks is -1.")
        ... except PlanParseError as err:
        ...     err.field
        'count'
    """

    def __init__(self, detail: str, *, field: str, text: str, position: int) -> None:
        self.detail = detail
        self.field = field
        self.text = text
        self.position = max(0, min(position, len(text)))
        super().__init__(f"{field}: {detail} (at character {self.position}: {self.snippet!r})")

    @property
    def snippet(self) -> str:
        """The text around :attr:`position` (a few dozen characters), for messages and logs."""
        start = max(0, self.position - _SNIPPET_RADIUS)
        return self.text[start : self.position + _SNIPPET_RADIUS]

    def __reduce__(self) -> tuple[object, ...]:
        # Keeps the error picklable (process pools) despite keyword-only arguments.
        return (_rebuild_parse_error, (self.detail, self.field, self.text, self.position))


def _rebuild_parse_error(detail: str, field: str, text: str, position: int) -> PlanParseError:
    return PlanParseError(detail, field=field, text=text, position=position)


class ConfigError(ProgressMonitorError, ValueError):
    """A configuration value is invalid; the message names the field and the value.

    Attributes:
        field: dotted path of the offending field, e.g. ``"count.window"``.
        value: the value that was given.
    """

    def __init__(self, field: str, value: object, detail: str) -> None:
        self.field = field
        self.value = value
        self.detail = detail
        super().__init__(f"{field}: {detail}, actual value: {value!r}")

    def __reduce__(self) -> tuple[object, ...]:
        return (ConfigError, (self.field, self.value, self.detail))


class StateError(ProgressMonitorError, RuntimeError):
    """An object was used out of order, e.g. ``step()`` before ``reset()``, or a bad saved state."""
