"""Logging that never holds an event loop: records go through a queue to one writer thread.

A process's log lines go to stderr, which for a launched agent is a pipe the launcher reads:
while that pipe is full (the launcher busy, a burst of refused payloads being logged), a plain
``StreamHandler`` waits in its write, on the thread that logged, which is the agent's loop (the
test suite's former slow-callback check caught an evaluator's flush taking 0.14 s during the fuzz test). Here the
loop only puts the record on a queue; a listener thread formats and writes it, in order.
"""

from __future__ import annotations

import atexit
import logging
import logging.handlers
import queue
import sys

FORMAT = "%(asctime)s %(name)s %(levelname)s %(message)s"


def configure(level: int) -> None:
    """Log at ``level`` and above to stderr through a writer thread (flushed at exit)."""
    records: queue.SimpleQueue[logging.LogRecord] = queue.SimpleQueue()
    stream = logging.StreamHandler(sys.stderr)
    stream.setFormatter(logging.Formatter(FORMAT))
    listener = logging.handlers.QueueListener(records, stream)
    logging.basicConfig(level=level, handlers=[logging.handlers.QueueHandler(records)], force=True)
    listener.start()
    atexit.register(listener.stop)
