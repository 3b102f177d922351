"""Logging that never holds an event loop: records go through a queue to one writer thread.

A process's log lines go to stderr, which for a launched agent is a pipe the launcher reads:
while that pipe is full (the launcher busy, a burst of refused payloads being logged), a plain
``StreamHandler`` waits in its write, on the thread that logged, which is the agent's loop (the
slow-callback check caught an evaluator's flush taking 0.14 s during the fuzz test). Here the
loop only puts the record on a queue; a listener thread writes it, in order.

The record is formatted once, by the queue's handler on the thread that logged (so a traceback
is rendered where it happened); the writer prints that text as it is. ``basicConfig`` gives a
handler without a formatter its own ``LEVEL:name:message`` one, which doubled every line's level
(``WARNING WARNING:cil.agent.teacher2:...``): both handlers get theirs here.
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
    stream.setFormatter(logging.Formatter("%(message)s"))  # the text QueueHandler.prepare made
    listener = logging.handlers.QueueListener(records, stream)
    # The queue handler renders the whole line (and any traceback) into the record, which the
    # writer prints as it is: given no formatter of its own, basicConfig's "LEVEL:name:message" went
    # in too, and every line read "... WARNING WARNING:cil.agent.teacher2:...".
    enqueue = logging.handlers.QueueHandler(records)
    enqueue.setFormatter(logging.Formatter(FORMAT))
    logging.basicConfig(level=level, handlers=[enqueue], force=True)
    listener.start()
    atexit.register(listener.stop)
