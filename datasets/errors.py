"""The one error every dataset reader raises, and the one shape of its message."""

from __future__ import annotations

from pathlib import Path


class DatasetError(ValueError):
    """A recording that cannot be read as demonstrations; the message names the file, where, and the fix."""


def unreadable(path: str | Path, exc: OSError) -> DatasetError:
    """A file the system would not let a reader open."""
    return dataset_error(path, None, f"cannot read it ({exc.strerror})", "check the path and its permissions")


def dataset_error(path: str | Path, where: int | str | None, problem: str, fix: str) -> DatasetError:
    """``FILE:LINE: problem; fix`` (``where`` a line number, another place such as ``range 3``, or
    None for the file as a whole): every reader words its errors so, so a user can go to the place."""
    place = f"{path}" if where is None else f"{path}:{where}"
    return DatasetError(f"{place}: {problem}; {fix}")
