"""Slow-callback check for an event loop: asyncio's debug mode, each slow callback reported to a file.

Nothing may block an agent's loop: one callback that runs long delays every query, liveliness
answer and message of that agent. With ``CIL_SLOW_CALLBACK_MS`` in the environment,
:func:`enable_from_env` turns on asyncio's debug mode with that ``slow_callback_duration`` (so
asyncio's other debug checks run too) and writes every callback asyncio reports as slow, one
line each, to ``$CIL_SLOW_CALLBACK_DIR/<pid>.txt``. The test suite sets both for every integration
test and fails a test whose agents left a report (tests/conftest.py).

A callback is reported only if it was slow by itself, not by what the machine did meanwhile
(Linux figures; elsewhere every slow callback counts):

- on a loaded machine the loop's thread waits for a CPU now and then, blocking or not: the time
  it spent runnable but not running (``/proc/<pid>/task/<tid>/schedstat``, second field) is not
  counted;
- in a virtual machine the hypervisor runs other guests on our CPUs, which the thread sees as
  time on a CPU: up to the most any CPU had stolen meanwhile (``/proc/stat``, steal) is not
  counted;
- this machine's DAMON pages cold file pages out: while the process reads pages back from disk
  (major page faults during the step) and its watchdog thread cannot run either, the time the
  loop's thread spent off a CPU, up to the watchdog's lateness, is not counted.

A step so excused goes to ``<pid>.excused`` instead, with the same figures. Each report names the
agent and shows where the loop's thread was when the callback passed the threshold (a watchdog
thread samples its stack), which asyncio's own message cannot tell for a task's step, with the
step's time on a CPU and off one, its garbage collection and page faults, and what other busy
threads were doing: a step can be off a CPU because it blocks, or because another thread holds
the GIL. Reported callbacks are not logged as well: the report is where they go.

The check covers a loop while its agents are up and none of them is starting (``starting`` when
an agent begins, ``up`` once it is set up, ``down`` when it stops): imports, model building and
the threads each Zenoh declaration starts belong to start-up, before an agent serves anything. A
callback step that spans the moment of arming counts only from then. Where several agents share
one loop (``launch.processes = "single"``), one agent's start-up or restart therefore goes
unchecked, though it holds the others' loop too.
"""

from __future__ import annotations

import asyncio
import asyncio.events
import collections
import contextvars
import gc
import logging
import os
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

ENV_MS = "CIL_SLOW_CALLBACK_MS"
ENV_DIR = "CIL_SLOW_CALLBACK_DIR"

_checks: dict[int, "_SlowCallbacks"] = {}  # thread ident -> the check of the loop running there
_original_run = asyncio.events.Handle._run
#: the agent whose code a callback runs (set by ``starting``; tasks and callbacks inherit it)
_agent: contextvars.ContextVar[str | None] = contextvars.ContextVar("loopcheck_agent", default=None)


class _Collections:
    """Seconds this process has spent in the garbage collector (any thread: it holds every one)."""

    total_s = 0.0
    _began = 0.0

    @classmethod
    def on_gc(cls, phase: str, info: dict) -> None:
        if phase == "start":
            cls._began = time.perf_counter()
        else:
            cls.total_s += time.perf_counter() - cls._began


def _timed_run(handle: asyncio.events.Handle) -> None:
    check = _checks.get(threading.get_ident())
    if check is None:
        return _original_run(handle)
    check.agent = handle._context.get(_agent)
    if check.agents_only and check.agent is None:  # not an agent's: the test's own code
        check.took = check.waited = 0.0
        return _original_run(handle)
    check.restart_clock()
    try:
        return _original_run(handle)
    finally:
        check.took = time.perf_counter() - check.started
        check.collecting = _Collections.total_s - check.collecting_before
        check.faults = check.major_faults() - check.faults_before
        on_cpu, waited = check.schedstat()
        check.on_cpu, check.waited = on_cpu - check.on_cpu_before, waited - check.waited_before
        check.started = None


class _SlowCallbacks(logging.Filter):
    """Sees asyncio's "Executing ... took ... seconds" warnings of one loop's thread."""

    def __init__(self, threshold_s: float, report: Path, label: str, agents_only: bool) -> None:
        super().__init__()
        self.threshold_s = threshold_s
        self.report = report
        self.label = label
        self.agents_only = agents_only
        self.agent: str | None = None  # the agent whose callback runs or ran last
        self.active = True
        self.thread = threading.get_ident()
        self.started: float | None = None  # when the running callback started (None: idle)
        self.stack: list[str] | None = None  # where the thread was once the callback ran too long
        self.took = self.waited = self.on_cpu = 0.0  # the last callback's time, its time waiting for a CPU, on one
        self.late = 0.0  # how late the watchdog woke at most while the callback ran (it needs the GIL)
        self.collecting = self.collecting_before = 0.0  # the process's garbage collections meanwhile
        self.faults = self.faults_before = 0  # the process's major page faults meanwhile (pages read from disk)
        self.began = 0.0  # when the last callback started
        self.steal: collections.deque[tuple[float, tuple[float, ...]]] = collections.deque(maxlen=200)
        self.others: list[str] = []  # what the process's other busy threads were doing then
        self.starting = self.up = 0  # agents of this loop starting, and up
        threading.Thread(target=self._watch, name="loopcheck", daemon=True).start()
        try:
            self._schedstat: int | None = os.open(f"/proc/self/task/{threading.get_native_id()}/schedstat",
                                                  os.O_RDONLY)
        except OSError:  # not Linux: every slow callback counts
            self._schedstat = None
        try:
            self._stat: int | None = os.open("/proc/self/stat", os.O_RDONLY)
        except OSError:
            self._stat = None
        self.on_cpu_before, self.waited_before = self.schedstat()

    @property
    def armed(self) -> bool:
        return self.up > 0 and self.starting == 0

    def restart_clock(self) -> None:
        """Time the running callback from now."""
        self.on_cpu_before, self.waited_before = self.schedstat()
        self.collecting_before = _Collections.total_s
        self.faults_before = self.major_faults()
        self.stack = None
        self.late = 0.0
        self.others = []
        self.started = self.began = time.perf_counter()

    def schedstat(self) -> tuple[float, float]:
        """Seconds this thread has spent on a CPU, and runnable waiting for one, since it started."""
        if self._schedstat is None:
            return 0.0, 0.0
        on_cpu, waiting = os.pread(self._schedstat, 64, 0).split()[:2]
        return int(on_cpu) / 1e9, int(waiting) / 1e9

    def major_faults(self) -> int:
        """Major page faults of this process so far: each a page (code, a mapped file) read back
        from disk, while the faulting thread, holding the GIL or not, waits."""
        if self._stat is None:
            return 0
        line = os.pread(self._stat, 1024, 0)
        return int(line[line.rindex(b")") + 2:].split()[9])

    def _watch(self) -> None:
        nap = self.threshold_s / 2
        while self.active:
            before = time.perf_counter()
            time.sleep(nap)
            woke = time.perf_counter()
            self.steal.append((woke, _stolen_s()))
            started = self.started
            if started is None:
                continue
            self.late = max(self.late, woke - before - nap)
            if self.stack is None and woke - started > self.threshold_s:
                frames = sys._current_frames()
                frame = frames.get(self.thread)
                if frame is not None:  # where in our code, not in the import machinery
                    self.stack = [line for line in traceback.format_stack(frame)
                                  if '"<frozen importlib' not in line][-6:]
                self.others = _busy_threads(frames, {self.thread, threading.get_ident()})

    def filter(self, record: logging.LogRecord) -> bool:
        if not record.msg.startswith("Executing %s took") or threading.get_ident() != self.thread:
            return True
        if self.armed and self.took - self.waited >= self.threshold_s:
            off_cpu = self.took - self.on_cpu - self.waited
            stolen = self.stolen_since(self.began)
            # the machine's doing, not the callback's: time the hypervisor ran another guest on
            # this CPU (it reads as time on a CPU), and time off a CPU while the process read
            # pages back from disk and its watchdog could not run either
            excused = min(self.on_cpu, stolen) + (min(off_cpu, self.late) if self.faults else 0.0)
            counted = self.took - self.waited - excused
            where = "".join(self.stack or ["    (no stack sampled)\n"]).rstrip().replace("\n", "\n    ")
            others = "".join(f"\n    other thread {line}" for line in self.others)
            report = self.report if counted >= self.threshold_s else self.report.with_suffix(".excused")
            with report.open("a", encoding="utf-8") as fh:
                fh.write(f"{self.agent or self.label}: {record.getMessage()} ({self.took:.3f} s while armed, "
                         f"{counted:.3f} s counted: {self.on_cpu:.3f} s on a CPU, of which up to {stolen:.3f} s stolen "
                         f"by the hypervisor; {self.waited:.3f} s waiting for a CPU; {off_cpu:.3f} s off one; "
                         f"{self.collecting:.3f} s of garbage collection; {self.faults} major page faults; "
                         f"watchdog up to {self.late:.3f} s late), at:\n    {where}{others}\n")
        return False

    def stolen_since(self, began: float) -> float:
        """Most seconds the hypervisor took from any one CPU since ``began`` (from the watchdog's
        last sample before it, to now): an upper bound of what it took from this thread's."""
        before = [stolen for at, stolen in self.steal if at <= began]
        now = _stolen_s()
        if not before or not now:
            return 0.0
        return max(0.0, *(b - a for a, b in zip(before[-1], now)))


_TICK_S = 1 / os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 0.01


def _stolen_s() -> tuple[float, ...]:
    """Seconds the hypervisor has run something else on each CPU (Linux ``/proc/stat``: steal)."""
    try:
        with open("/proc/stat", "rb") as fh:
            return tuple(int(line.split()[8]) * _TICK_S for line in fh
                         if line.startswith(b"cpu") and line[3:4].isdigit())
    except (OSError, IndexError, ValueError):
        return ()


def _busy_threads(frames: dict[int, Any], skip: set[int]) -> list[str]:
    """``name: file:line in function`` of each thread not idling in ``threading``/``queue`` waits."""
    names = {thread.ident: thread.name for thread in threading.enumerate()}
    busy = []
    for ident, frame in frames.items():
        code = frame.f_code
        if ident in skip or code.co_filename.endswith(("threading.py", "queue.py", "selectors.py")):
            continue
        busy.append(f"{names.get(ident, ident)}: {code.co_filename}:{frame.f_lineno} in {code.co_name}")
    return busy


def enable_from_env(loop: asyncio.AbstractEventLoop | None = None, label: str = "", agents_only: bool = False) -> bool:
    """Turn the check on for ``loop`` (default: the running one) when the environment asks.

    Each report starts with the agent whose callback it was (else ``label``). ``agents_only``:
    time only agents' callbacks, for a loop that runs other code too (a test's, beside the
    agents it starts)."""
    threshold_ms, folder = os.environ.get(ENV_MS), os.environ.get(ENV_DIR)
    if not threshold_ms or not folder:
        return False
    loop = loop or asyncio.get_running_loop()
    check = _SlowCallbacks(float(threshold_ms) / 1000, Path(folder) / f"{os.getpid()}.txt",
                           label or f"pid {os.getpid()}", agents_only)
    loop.set_debug(True)
    loop.slow_callback_duration = check.threshold_s
    asyncio.events.Handle._run = _timed_run
    if _Collections.on_gc not in gc.callbacks:
        gc.callbacks.append(_Collections.on_gc)
    _checks[check.thread] = check
    logging.getLogger("asyncio").addFilter(check)
    return True


def disable(loop: asyncio.AbstractEventLoop) -> None:
    """Turn the check of ``loop`` (running on this thread) off again."""
    check = _checks.pop(threading.get_ident(), None)
    if check is not None:
        check.active = False
        logging.getLogger("asyncio").removeFilter(check)
        loop.set_debug(False)


def starting(agent: str) -> None:
    """``agent`` begins its start-up on this thread's loop, in the current task: the loop is not
    checked meanwhile, and what this task and the tasks it creates run is that agent's."""
    _agent.set(agent)
    check = _checks.get(threading.get_ident())
    if check is not None:
        check.starting += 1


def up() -> None:
    """The agent that was starting now serves: once none is starting, the check counts."""
    check = _checks.get(threading.get_ident())
    if check is not None:
        check.starting -= 1
        check.up += 1
        if check.armed and check.started is not None:
            check.restart_clock()  # the running step's start-up part is not counted


def down(was_up: bool) -> None:
    """An agent of this loop stopped (``was_up``: after ``up``, else during its start-up)."""
    check = _checks.get(threading.get_ident())
    if check is not None:
        if was_up:
            check.up -= 1
        else:
            check.starting -= 1

