"""The interpreter settings that keep every agent's event loop of a process answering.

Two things of CPython stall a loop however little its callbacks do, and both grow with what else
the process runs (a ``launch.processes = "namespace"`` process runs a robot's five agents, each
with its worker threads):

- **The GIL's switch interval.** A thread that gives up the GIL (any system call, Zenoh, a
  wait) gets it back only when the holder is asked to drop it, which the holder does after the
  switch interval, 5 ms by default. With four computing threads, a loop step making ten such calls
  took 127 ms at the 99th percentile (174 ms at worst); at 1 ms, 29 ms (38 ms). Agent processes use
  ``launch.gil_switch_ms`` (default 1 ms), set by ``set_gil_switch``.
- **Full garbage collections.** A full collection walks every tracked object while holding the
  GIL, stalling every thread. After start-up an agent process holds about 190k of them (zenoh,
  rerun, pybullet, OpenCV, hmmlearn, scipy, pydantic), nearly all alive until it exits: one full
  collection of them took 43-54 ms on a quiet machine. While agents serve, the objects their
  process held when they came up are frozen out of the collector (``gc.freeze``), so full
  collections see only what was made since. Garbage frozen with them is not lost: when the
  process's last agent stops, they are unfrozen and collected as usual (the test suite runs agents
  in its own process, test after test).

The test suite's slow-callback check (runtime.loopcheck) found both: steps off a CPU with the
watchdog thread itself late, because another thread held the GIL.
"""

from __future__ import annotations

import gc
import sys

_serving = 0  # agents of this process that are up


def agent_up() -> None:
    """An agent of this process now serves: freeze what exists."""
    global _serving
    _serving += 1
    gc.freeze()


def agent_down() -> None:
    """An agent that was up stopped: once none is, the frozen objects are collected again."""
    global _serving
    _serving -= 1
    if _serving == 0:
        gc.unfreeze()


def set_gil_switch(ms: float) -> None:
    """Let a thread waiting for the GIL have it after ``ms`` milliseconds (``sys.setswitchinterval``)."""
    sys.setswitchinterval(ms / 1000)
