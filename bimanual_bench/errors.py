"""Errors that say where bad input is: the file, the frame, the field, and what was expected."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


class BimanualBenchError(Exception):
    """Base class of every error this package raises on purpose."""


class UsageError(BimanualBenchError, ValueError):
    """A command line that cannot run as given: an option's value or a combination of options is wrong (the
    command-line programs exit with code 2, as for argparse's own errors)."""


@contextmanager
def option_errors(option: str | None = None) -> Iterator[None]:
    """Turn the errors raised while a command checks its options into :class:`UsageError` (prefixed ``option: ``)."""
    try:
        yield
    except UsageError:
        raise
    except BimanualBenchError as exc:
        raise UsageError(f"{option}: {exc}" if option else str(exc)) from exc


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
