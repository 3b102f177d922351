"""The interpreter policy of a process that serves agents: what keeps every event loop in it answering.

Two things of CPython stall a loop however little its callbacks do, and both grow with what else
the process runs (a ``launch.processes = "namespace"`` process runs a robot's five agents, each
with its worker threads):

- **The GIL's switch interval.** A thread that gives up the GIL (any system call, Zenoh, a
  wait) gets it back only when the holder is asked to drop it, which the holder does after the
  switch interval, 5 ms by default. With four computing threads, a loop step making ten such calls
  took 127 ms at the 99th percentile (174 ms at worst); at 1 ms, 29 ms (38 ms):
  ``launch.gil_switch_ms`` (default 1 ms).
- **Full garbage collections.** A full collection walks every tracked object while holding the
  GIL, stalling every thread. After start-up an agent process holds about 190k of them (zenoh,
  rerun, pybullet, OpenCV, hmmlearn, scipy, pydantic), nearly all alive until it exits: one full
  collection of them took 43-54 ms on a quiet machine. Once the process's agents are up, the
  objects it holds are frozen out of the collector (``gc.freeze``, ``launch.freeze_heap``), so full
  collections see only what was made since. Garbage frozen with them is not lost: leaving the
  policy unfreezes them (the test suite runs agents in its own process, test after test).

Each process entry point (``cil launch``, a spawned agent or group process, ``cil attach``,
``cil.testing``'s agents on a test's loop) applies one ``InterpreterPolicy`` built from its
config's ``[launch]`` table, around all it runs, and calls the ``ready`` it gets when an agent is
up; nothing else in the runtime touches these settings. The agents' lag probes
(``runtime.lag``) show what the loops get.
"""

from __future__ import annotations

import contextlib
import gc
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Protocol


class _LaunchTable(Protocol):
    gil_switch_ms: float
    freeze_heap: bool


@dataclass(frozen=True)
class InterpreterPolicy:
    """The GIL switch interval and the start-up heap freeze of one process (picklable: a launcher
    hands it to the processes it spawns)."""

    gil_switch_ms: float
    freeze_heap: bool

    @classmethod
    def of(cls, launch: _LaunchTable) -> "InterpreterPolicy":
        """The policy a config's ``[launch]`` table (``runtime.config.LaunchSettings``) sets."""
        return cls(gil_switch_ms=launch.gil_switch_ms, freeze_heap=launch.freeze_heap)

    @contextlib.contextmanager
    def applied(self) -> Iterator[Callable[..., None]]:
        """Hold this policy for what runs inside; restore the interpreter's settings on exit (and
        hand what was frozen back to the collector).

        Yields ``ready``: call it each time an agent of the process is up (it takes and ignores
        the agent, so it can be the serve functions' ``ready`` itself); it freezes what the
        process holds then, its start-up done.
        """
        switch_s = sys.getswitchinterval()
        froze = False

        def ready(*_: Any) -> None:
            nonlocal froze
            if self.freeze_heap:
                gc.freeze()
                froze = True

        sys.setswitchinterval(self.gil_switch_ms / 1000)
        try:
            yield ready
        finally:
            sys.setswitchinterval(switch_s)
            if froze:
                gc.unfreeze()
