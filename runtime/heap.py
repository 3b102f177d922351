"""While agents serve, the objects their process held when they came up are kept out of the
garbage collector's full collections.

A full collection walks every tracked object while holding the GIL, so it stalls every thread of
the process, each agent's event loop included. After start-up an agent process holds about 190k
of them (zenoh, rerun, pybullet, OpenCV, hmmlearn, scipy, pydantic), nearly all alive until it
exits: one full collection of them took 43-54 ms on a quiet machine and over 0.1 s on a busy one,
which is how the test suite's slow-callback check (runtime.loopcheck) saw steps run long with the
watchdog itself late. Freezing them (``gc.freeze``) leaves full collections only what was made
since. Garbage frozen with them is not lost: when the process's last agent stops, they are
unfrozen and collected as usual (the test suite runs agents in its own process, test after test).
"""

from __future__ import annotations

import gc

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
