"""What every adapter shares: reading the answer, noticing it is never there, new prompts, pass-through."""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Literal

from progress_monitor._errors import StateError
from progress_monitor._plan import Plan

__all__ = [
    "AnswerWatch",
    "NewPromptPolicy",
    "check_new_prompt_policy",
    "is_new_prompt",
    "new_prompt_error",
    "pass_through",
    "read_answer",
]

Answer = str | Plan | None
NewPromptPolicy = Literal["reset", "raise"]
"""What an adapter does when the task prompt changes mid-episode: start a new episode, or raise."""


def read_answer(result: Mapping[str, Any], reader: str | Callable[[Mapping[str, Any]], Answer]) -> Answer:
    """The answer (text, :class:`Plan` or ``None``) that ``reader`` finds in ``result``.

    Example:
        >>> read_answer({"text": "The number of subtasks is 1."}, "text")
        'The number of subtasks is 1.'
    """
    value = result.get(reader) if isinstance(reader, str) else reader(result)
    if value is not None and not isinstance(value, (str, Plan)):
        raise TypeError(f"the answer must be a str, a Plan or None, actual type: {type(value).__name__}")
    return value


class AnswerWatch:
    """Notices an ``answer=`` key or attribute that is never there (a typo gives "no answer" forever).

    :meth:`seen` is told, at every query, whether the answer's key (or attribute) was present. The
    first query without it warns once (``RuntimeWarning``); ``limit`` queries in a row without it
    raise :class:`StateError` naming what was looked for and what was there. A present key holding
    ``None`` (the model gave no answer) is fine.

    Args:
        owner: the adapter's name, for messages.
        what: what is looked for, e.g. ``"result key 'text'"``.
        limit: queries in a row without the answer before raising (``None``: only warn).
    """

    def __init__(self, owner: str, what: str, limit: int | None) -> None:
        if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
            raise ValueError(f"missing_answer_limit must be an integer >= 1 or None, actual value: {limit!r}")
        self.owner, self.what, self.limit = owner, what, limit
        self.missing = 0
        self._warned = False

    def seen(self, present: bool, available: Iterable[str] = ()) -> None:
        """Record one query; raises after ``limit`` queries in a row without the answer."""
        if present:
            self.missing = 0
            return
        self.missing += 1
        there = sorted(str(k) for k in available)
        shown = f"; there are: {there[:20]}" if there else ""
        if self.limit is not None and self.missing >= self.limit:
            raise StateError(
                f"{self.owner}: no answer under {self.what} in {self.missing} queries in a row{shown}; "
                "pass answer= naming where the model's text is"
            )
        if not self._warned:
            self._warned = True
            warnings.warn(
                f"{self.owner}: no answer under {self.what} at this query{shown}; the monitor sees "
                "'no answer' (pass answer= naming where the model's text is)",
                RuntimeWarning,
                stacklevel=4,
            )


def is_new_prompt(prompt: Any, task: str, instruction: str, rewind_instruction: str) -> bool:
    """Whether ``prompt`` names another task than the episode's (not the task, nor an instruction
    the monitor itself gives: a loop may pass :attr:`Decision.instruction` back as the prompt)."""
    return isinstance(prompt, str) and prompt not in (task, instruction, rewind_instruction)


def new_prompt_error(owner: str, task: str, prompt: str) -> StateError:
    return StateError(
        f"{owner}: the prompt changed from {task!r} to {prompt!r} mid-episode; call reset() between "
        "episodes, or pass on_new_prompt='reset'"
    )


def pass_through(wrapper: Any, inner: Any, name: str) -> Any:
    """``inner``'s attribute ``name``; a bound method that returns ``inner`` itself (``.eval()``,
    ``.to(device)``, ``.train()``...) returns ``wrapper`` instead, so chaining keeps the monitor."""
    value = getattr(inner, name)
    if not inspect.ismethod(value) or value.__self__ is not inner:
        return value

    def method(*args: Any, **kwargs: Any) -> Any:
        out = value(*args, **kwargs)
        return wrapper if out is inner else out

    method.__name__ = name
    method.__doc__ = value.__doc__
    return method


def check_new_prompt_policy(value: Any) -> NewPromptPolicy:
    if value not in ("reset", "raise"):
        raise ValueError(f"on_new_prompt must be 'reset' or 'raise', actual value: {value!r}")
    return value  # type: ignore[no-any-return]
