"""The one error every dataset reader raises."""

from __future__ import annotations


class DatasetError(ValueError):
    """A recording that cannot be read as demonstrations; the message names the file, where, and the fix."""
