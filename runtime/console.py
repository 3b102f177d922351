"""Lines for the user's console, from any process of a run, and what happens when no one reads them.

Every agent process of a launch shares the launcher's stdout. ``print`` writes the text and
its newline as two writes when output is unbuffered (``PYTHONUNBUFFERED``, as tests and CI
run), so another process's line could land between them (``... (1/1)down: teacher``). One
write per whole line keeps lines whole: a pipe writes up to 4 KiB atomically.

When the reader of stdout goes (``cil bag info FILE | head``), a write raises BrokenPipeError,
and so would the interpreter's last flush at exit. A command then ends quietly, as a Unix tool
killed by SIGPIPE does: stdout is pointed at /dev/null and the exit status is 128 + SIGPIPE.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
from typing import NoReturn

#: exit status of a command whose output's reader went away (a shell's for SIGPIPE)
EXIT_PIPE_CLOSED = 128 + signal.SIGPIPE


def say(line: str) -> None:
    """Print ``line`` on stdout in one write and flush it (progress of a long run); when nobody
    reads stdout any more, the line is dropped and the run goes on."""
    try:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()
    except BrokenPipeError:
        stdout_gone()


def stdout_gone() -> None:
    """Send what is still buffered, and anything printed later, to /dev/null (no second error at exit)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


def exit_at_once(code: int) -> NoReturn:
    """End the process with ``code`` now, its output flushed, without the interpreter's finalization:
    for a command whose Zenoh session is closed and whose work is done (``exit_at_once`` in its
    parser's defaults). Zenoh's native threads outlive a closed session and may still touch Python
    (a callback they drop, a query that times out); one that does while the interpreter finalizes
    is made to exit by Python and, unwinding through Rust, aborts the process: `cil record` once ended
    with SIGABRT ("FATAL: exception not rethrown") after writing its file and its summary."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (BrokenPipeError, ValueError):
            pass
    os._exit(code)
