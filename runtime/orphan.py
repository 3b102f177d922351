"""An agent process stops when its launcher is gone, however the launcher ended.

A launcher that stops normally terminates its agents; one killed with SIGKILL (or crashing)
cannot, and its agents would go on serving, holding ports, run folders and CPUs, with nobody to
supervise them. Linux's ``PR_SET_PDEATHSIG`` is tied to the thread that started the child, not to
the process, so instead a thread of the agent's process watches its launcher and, once it has
ended, sends its own process SIGTERM, which stops its agents the way the launcher would. It
watches a pidfd of the launcher where the OS has them: an agent forked from the launcher's fork
server is the server's child, and the server outlives the launcher while any agent lives. Without
pidfds an agent is spawned by the launcher itself and watches for being re-parented.
"""

from __future__ import annotations

import os
import select
import signal
import threading
import time


def pidfds_work() -> bool:
    """Whether this OS gives a process's pidfd (Linux 5.3 and later)."""
    try:
        os.close(os.pidfd_open(os.getpid()))
    except (AttributeError, OSError):
        return False
    return True


def stop_when_orphaned(launcher_pid: int, poll_s: float = 0.5) -> threading.Thread:
    """Watch, on a daemon thread, for the process ``launcher_pid`` to end (at once if it has)."""
    pidfd: int | None = None
    if pidfds_work():
        try:
            pidfd = os.pidfd_open(launcher_pid)
        except ProcessLookupError:
            pass  # ended already: the watch stops this process at once

    def watch() -> None:
        if pidfd is not None:
            select.select([pidfd], [], [])  # readable once the launcher has ended, reaped or not
        else:
            while os.getppid() == launcher_pid:
                time.sleep(poll_s)
        os.kill(os.getpid(), signal.SIGTERM)

    thread = threading.Thread(target=watch, name="orphan-watch", daemon=True)
    thread.start()
    return thread
