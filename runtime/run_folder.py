"""A run folder belongs to one launch at a time, and says how its last launch ended.

Agents keep their progress in the run folder (the teacher's lessons, the memory's ledger and
snapshots), so a launch into the folder of a run that was stopped or crashed resumes it. Two
launches into one folder at once would interleave those files; a launch into the folder of a run
that completed has nothing left to do and would only wait for ``launch.max_run_s``. Both are
refused before anything starts. ``launch.lock`` (an advisory lock, released by the kernel however
the launcher ends) marks a folder in use; ``launch.json`` records the last launch's pid and how
it ended.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import time
from pathlib import Path

from cil.runtime.config import ConfigError

LOCK = "launch.lock"
STATE = "launch.json"


class RunFolder:
    """The claim of one launch on its folder: ``claim`` it, ``end`` it with how the run ended."""

    def __init__(self, path: Path, lock_fd: int, previous: dict | None) -> None:
        self.path = path
        self._lock_fd = lock_fd
        self.previous = previous  #: the last launch's record, None for a new folder
        self._record: dict = {}  #: this launch's, as written to ``launch.json``

    @classmethod
    def claim(cls, path: Path) -> "RunFolder":
        """Take ``path`` for this launch, or raise ConfigError saying who has it or why not."""
        path.mkdir(parents=True, exist_ok=True)
        previous = _read(path / STATE)
        fd = os.open(path / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            who = f"pid {previous['pid']}" if previous else "another process"
            raise ConfigError(f"--out {path}: the folder is in use by the launch of {who}; choose another "
                              "--out, or stop that run first") from None
        if previous is not None and previous.get("status") == "completed":
            os.close(fd)
            raise ConfigError(f"--out {path}: holds a run that completed at {previous.get('ended', '?')}; its "
                              "agents have nothing left to do. Choose another --out, or delete the folder to "
                              "run it again")
        folder = cls(path, fd, previous)
        folder._write({"pid": os.getpid(), "started": _now(), "status": "running"})
        return folder

    def end(self, status: str, reason: str) -> None:
        """Record how the run ended (``completed``: nothing is left to resume) and release the folder."""
        self._write({**self._record, "status": status, "reason": reason, "ended": _now()})
        os.close(self._lock_fd)

    def _write(self, record: dict) -> None:
        self._record = record
        tmp = self.path / (STATE + ".tmp")
        tmp.write_text(json.dumps(record, indent=1) + "\n")
        os.replace(tmp, self.path / STATE)


def _read(path: Path) -> dict | None:
    with contextlib.suppress(FileNotFoundError, ValueError):
        record = json.loads(path.read_text())
        if isinstance(record, dict):
            return record
    return None


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")
