"""Errors of the curation pipeline: each names the demonstration (and the frame, when known)."""

from __future__ import annotations

__all__ = ["AnnotationError", "CurationError"]


class CurationError(ValueError):
    """A demonstration could not be turned into training records.

    Attributes:
        detail: what was wrong, in words.
        demo: the demonstration id, or ``None`` when unknown.
        frame: the frame index in that demonstration, or ``None`` when the problem is not one frame's.

    Example:
        >>> str(CurationError("gripper signal is NaN", demo="demo_3", frame=57))
        "demo 'demo_3', frame 57: gripper signal is NaN"
    """

    def __init__(self, detail: str, *, demo: str | None = None, frame: int | None = None) -> None:
        self.detail = detail
        self.demo = demo
        self.frame = frame
        where = []
        if demo is not None:
            where.append(f"demo {demo!r}")
        if frame is not None:
            where.append(f"frame {frame}")
        super().__init__(f"{', '.join(where)}: {detail}" if where else detail)

    def __reduce__(self) -> tuple[object, ...]:
        return (_rebuild, (type(self), self.detail, self.demo, self.frame))


def _rebuild(cls: type[CurationError], detail: str, demo: str | None, frame: int | None) -> CurationError:
    return cls(detail, demo=demo, frame=frame)


class AnnotationError(CurationError):
    """An annotation file does not follow the schema; the message names file, demo, segment and field.

    Example:
        >>> str(AnnotationError("a.json", "must be an integer", demo="demo_0", segment=1, field="start"))
        "a.json: demo 'demo_0', segment 1, field 'start': must be an integer"
    """

    def __init__(
        self,
        path: str,
        detail: str,
        *,
        demo: str | None = None,
        segment: int | None = None,
        field: str | None = None,
    ) -> None:
        self.path = path
        self.segment = segment
        self.field = field
        where = [path]
        if demo is not None:
            where.append(f"demo {demo!r}")
        if segment is not None:
            where.append(f"segment {segment}")
        if field is not None:
            where.append(f"field {field!r}")
        text = ", ".join(where[1:])
        self.detail = detail
        self.demo = demo
        self.frame = None
        ValueError.__init__(self, f"{path}: {text + ': ' if text else ''}{detail}")

    def __reduce__(self) -> tuple[object, ...]:
        return (
            _rebuild_annotation,
            (self.path, self.detail, self.demo, self.segment, self.field),
        )


def _rebuild_annotation(
    path: str, detail: str, demo: str | None, segment: int | None, field: str | None
) -> AnnotationError:
    return AnnotationError(path, detail, demo=demo, segment=segment, field=field)
