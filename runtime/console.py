"""Lines for the user's console, from any process of a run.

Every agent process of a launch shares the launcher's stdout. ``print`` writes the text and
its newline as two writes when output is unbuffered (``PYTHONUNBUFFERED``, as tests and CI
run), so another process's line could land between them (``... (1/1)down: teacher``). One
write per whole line keeps lines whole: a pipe writes up to 4 KiB atomically.
"""

from __future__ import annotations

import sys


def say(line: str) -> None:
    """Print ``line`` on stdout in one write and flush it (progress of a long run)."""
    sys.stdout.write(line + "\n")
    sys.stdout.flush()
