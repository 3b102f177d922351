"""An agent process stops when its launcher is gone, however the launcher ended.

A launcher that stops normally terminates its agents; one killed with SIGKILL (or crashing)
cannot, and its agents would go on serving, holding ports, run folders and CPUs, with nobody to
supervise them. Linux's ``PR_SET_PDEATHSIG`` is tied to the thread that started the child, not to
the process, so instead a thread of the agent's process watches its parent: once the process has
been re-parented, it sends itself SIGTERM, which stops its agents the way the launcher would.
"""

from __future__ import annotations

import os
import signal
import threading
import time


def stop_when_orphaned(launcher_pid: int, poll_s: float = 0.5) -> threading.Thread:
    """Watch, on a daemon thread, for this process's parent to stop being ``launcher_pid``."""

    def watch() -> None:
        while os.getppid() == launcher_pid:
            time.sleep(poll_s)
        os.kill(os.getpid(), signal.SIGTERM)

    thread = threading.Thread(target=watch, name="orphan-watch", daemon=True)
    thread.start()
    return thread
