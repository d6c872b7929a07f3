"""Subtask descriptions: from the task's structure through templates, or kept from annotations."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

from progress_monitor import description_problem
from spr_reference.curation.episode import DemoEpisode, GoalSpec
from spr_reference.curation.errors import CurationError
from spr_reference.curation.segmentation import Segment

__all__ = ["Describer", "TemplateDescriber", "expected_subtasks"]


@runtime_checkable
class Describer(Protocol):
    """Gives every segment a description."""

    def describe(self, episode: DemoEpisode, segments: tuple[Segment, ...]) -> tuple[Segment, ...]:
        """``segments`` with descriptions filled in (those that already have one keep it)."""
        ...


def expected_subtasks(goals: tuple[GoalSpec, ...]) -> list[tuple[str, GoalSpec]]:
    """The ``(kind, goal)`` subtasks a pick-and-place demonstration of ``goals`` goes through.

    An ``on``/``in`` goal is a grasp then a release; a ``lift`` goal is a grasp then a hold.

    Example:
        >>> [k for k, _ in expected_subtasks((GoalSpec("on", "bowl", "plate"),))]
        ['grasp', 'release']
    """
    out: list[tuple[str, GoalSpec]] = []
    for goal in goals:
        out.append(("grasp", goal))
        out.append(("hold" if goal.relation == "lift" else "release", goal))
    return out


@dataclass(frozen=True, slots=True)
class TemplateDescriber:
    """Descriptions from the task's goals through templates.

    Segments that already carry a description (from an annotation file) keep it. The others must
    line up one-to-one with :func:`expected_subtasks` of ``episode.task``; a mismatch raises
    :class:`CurationError` naming the demo (the demonstration did something the task does not say).
    Without a task structure, ``generic`` texts by segment kind are used.

    Args:
        pick: template of a grasp subtask (``{object}``).
        place: template of a release subtask (``{relation}``, ``{target}``, ``{object}``).
        lift: template of a hold subtask at the end of a lift (``{object}``).
        generic: descriptions by segment kind when the episode has no task structure.

    Example:
        >>> import numpy as np
        >>> from spr_reference.curation.episode import TaskStructure
        >>> ep = DemoEpisode("d", "put the bowl on the plate", np.zeros((9, 7)),
        ...              task=TaskStructure((GoalSpec("on", "black bowl", "plate"),)))
        >>> segs = (Segment(0, 3, kind="grasp"), Segment(4, 8, kind="release"))
        >>> [s.description for s in TemplateDescriber().describe(ep, segs)]
        ['pick up the black bowl', 'place it on the plate']
    """

    pick: str = "pick up the {object}"
    place: str = "place it {relation} the {target}"
    lift: str = "lift it up"
    generic: tuple[tuple[str, str], ...] = (
        ("grasp", "grasp the object"),
        ("release", "release the object"),
        ("hold", "hold it up"),
    )

    def describe(self, episode: DemoEpisode, segments: tuple[Segment, ...]) -> tuple[Segment, ...]:
        """``segments`` with descriptions (see the class docstring)."""
        missing = [i for i, s in enumerate(segments) if s.description is None]
        if not missing and (segments or episode.task is None or not episode.task.goals):
            return segments  # annotated (a demo with goals but no subtask at all is refused below)
        out = list(segments)
        if episode.task is None or not episode.task.goals:
            generic = dict(self.generic)
            for i in missing:
                if segments[i].kind not in generic:
                    raise CurationError(
                        f"segment {i} ({segments[i].kind}) has no description and the episode has no task "
                        "structure to describe it",
                        demo=episode.demo_id,
                        frame=segments[i].end,
                    )
                out[i] = replace(
                    segments[i], description=self._checked(generic[segments[i].kind], episode, i)
                )
            return tuple(out)
        expected = expected_subtasks(episode.task.goals)
        if len(expected) != len(segments):
            kinds = ", ".join(f"{s.kind}@{s.end}" for s in segments)
            raise CurationError(
                f"found {len(segments)} subtasks ({kinds}) but the task's goals give {len(expected)} "
                f"({', '.join(k for k, _ in expected)})",
                demo=episode.demo_id,
            )
        for i in missing:
            kind, goal = expected[i]
            if not _fits(segments[i].kind, kind, last=i == len(segments) - 1, episode=episode):
                raise CurationError(
                    f"subtask {i} is a {segments[i].kind} but the task expects a {kind} here",
                    demo=episode.demo_id,
                    frame=segments[i].end,
                )
            template = {"grasp": self.pick, "release": self.place, "hold": self.lift}[kind]
            text = template.format(object=goal.obj, relation=goal.relation, target=goal.target or "")
            out[i] = replace(segments[i], description=self._checked(text, episode, i))
        return tuple(out)

    @staticmethod
    def _checked(text: str, episode: DemoEpisode, index: int) -> str:
        problem = description_problem(text)
        if problem is not None:
            raise CurationError(f"description of subtask {index} {problem}: {text!r}", demo=episode.demo_id)
        return text


def _fits(found: str, expected: str, *, last: bool, episode: DemoEpisode) -> bool:
    """Whether a segment of kind ``found`` can be the subtask of kind ``expected``.

    A final ``hold`` counts as the final ``release`` of a successful episode: the episode stops at
    the first success, which for "place it in the basket" can come while the object is still
    held inside the basket, before the gripper opens.
    """
    if found in (expected, "annotated"):
        return True
    succeeded = episode.meta.get("success", True) is not False
    return found == "hold" and expected == "release" and last and succeeded
