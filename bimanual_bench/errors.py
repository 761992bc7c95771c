"""Errors that say where bad input is: the file, the frame, the field, and what was expected."""

from __future__ import annotations


class BimanualBenchError(Exception):
    """Base class of every error this package raises on purpose."""


class KitFormatError(BimanualBenchError, ValueError):
    """Input that does not follow the KIT format; the message names the file, frame and field."""

    def __init__(
        self, message: str, *, file: str | None = None, frame: int | None = None, field: str | None = None
    ) -> None:
        self.reason = message
        self.file = None if file is None else str(file)
        self.frame = frame
        self.field = field
        where = []
        if self.file is not None:
            where.append(self.file)
        if frame is not None:
            where.append(f"frame {frame}")
        if field is not None:
            where.append(f"field {field!r}")
        super().__init__(f"{', '.join(where)}: {message}" if where else message)
