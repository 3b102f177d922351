"""Import a C extension that prints a banner at import time, without the banner.

pybullet prints ``pybullet build time: ...`` from C (on stderr in the wheels here, stdout in
others) in every process that imports it: four lines per launch that are not the system's.
Python-level redirection cannot catch a C ``printf``, so the helper points file descriptors 1
and 2 at a temporary file for the import, flushes C's stdio buffers, and writes back whatever
else was printed meanwhile, so no real output is lost. One import at a time: the descriptors are
the process's, and agents sharing a process (``launch.processes = "single"``) build their
simulations on worker threads side by side; two redirections interleaved would leave stdout
pointing at a closed temporary file.
"""

from __future__ import annotations

import ctypes
import importlib
import os
import re
import sys
import tempfile
import threading
from types import ModuleType
from typing import IO


_redirecting = threading.Lock()


def import_quietly(module_name: str, banner: str) -> ModuleType:
    """``importlib.import_module(module_name)`` with output lines matching ``banner`` dropped."""
    with _redirecting:  # and after it: a module another thread is still importing is not ready
        if module_name in sys.modules:
            return sys.modules[module_name]
        return _import_redirected(module_name, banner)


def _import_redirected(module_name: str, banner: str) -> ModuleType:
    pattern = re.compile(banner)
    sys.stdout.flush()
    sys.stderr.flush()
    captured: list[tuple[int, int, IO[bytes]]] = []
    for fd in (1, 2):
        tmp = tempfile.TemporaryFile()
        captured.append((fd, os.dup(fd), tmp))
        os.dup2(tmp.fileno(), fd)
    try:
        return importlib.import_module(module_name)
    finally:
        ctypes.CDLL(None).fflush(None)  # C's stdout buffer, before fd 1 points back
        for fd, saved, tmp in captured:
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            kept = [line for line in tmp.read().splitlines(keepends=True)
                    if not pattern.match(line.decode(errors="replace"))]
            tmp.close()
            if kept:
                os.write(fd, b"".join(kept))
