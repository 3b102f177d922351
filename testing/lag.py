"""Reading agents' event-loop lag in tests: collect it, report it, assert on it.

Every agent measures how late its loop runs what is due (``runtime.lag``) and serves the figures
in its info. A test whose point is responsiveness asserts on them (``assert_responsive``); the
others let the kit's plugin list them at the end of the run, so a loop that got slower shows up
before it fails anything. A launched system's agents stop with their run, so ``LagWatch`` reads
them while it runs and keeps each agent's last reading (the figures cover the agent's life so far).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Mapping

from cil.runtime.schemas import LoopLag
from cil.testing.network import Client

#: what a responsive agent's loop keeps its 99th percentile under (what a person notices)
RESPONSIVE_P99_MS = 100.0


def lag_lines(figures: Mapping[str, LoopLag]) -> list[str]:
    """One line per agent: p50, p99, max (ms) and samples."""
    return [f"{label}: p50 {f.p50_ms:g} ms, p99 {f.p99_ms:g} ms, max {f.max_ms:g} ms ({f.samples} samples)"
            for label, f in sorted(figures.items())]


def assert_responsive(figures: Mapping[str, LoopLag], p99_ms: float = RESPONSIVE_P99_MS) -> None:
    """Fail unless there are figures and every agent's loop lag has its 99th percentile under ``p99_ms``."""
    if not figures:
        raise AssertionError("no agent's loop lag was read")
    late = [label for label, f in figures.items() if not f.samples or f.p99_ms >= p99_ms]
    if late:
        raise AssertionError(f"loop lag p99 of {', '.join(sorted(late))} not under {p99_ms:g} ms (or never "
                             "measured):\n" + "\n".join(lag_lines(figures)))


class LagRecord:
    """The lag figures of one test's agents, as last read (the ``cil_lag`` fixture; the plugin
    lists every test's at the end of the run)."""

    def __init__(self, test: str) -> None:
        self.test = test
        self.figures: dict[str, LoopLag] = {}

    def add(self, figures: Mapping[str, LoopLag]) -> None:
        self.figures.update(figures)


class LagWatch:
    """Reads every live agent's lag through ``client`` each ``every_s`` seconds while in its
    ``async with``; ``figures`` keeps each agent's last reading, by ``<namespace>/<name>`` (an
    agent restarted meanwhile, a new process, also as ``<namespace>/<name> (pid N)`` for the
    earlier one)."""

    def __init__(self, client: Client, namespaces: str = "**", every_s: float = 1.0) -> None:
        self.client = client
        self.namespaces = namespaces
        self.every_s = every_s
        self.figures: dict[str, LoopLag] = {}
        self._pids: dict[str, int] = {}
        self._task: asyncio.Task | None = None

    async def read(self) -> None:
        """Read every live agent's figures now."""
        for label, info in (await self.client.infos(self.namespaces)).items():
            before = self._pids.get(label)
            if before is not None and before != info.pid:  # restarted: keep what the earlier one had
                self.figures[f"{label} (pid {before})"] = self.figures[label]
            self._pids[label] = info.pid
            self.figures[label] = info.loop_lag

    async def _watch(self) -> None:
        while True:
            with contextlib.suppress(Exception):  # a reading lost to a busy moment: the next one comes
                await self.read()
            await asyncio.sleep(self.every_s)

    async def __aenter__(self) -> "LagWatch":
        self._task = asyncio.get_running_loop().create_task(self._watch(), name="cil-lag-watch")
        return self

    async def __aexit__(self, *exc: object) -> None:
        assert self._task is not None
        self._task.cancel()
        await asyncio.gather(self._task, return_exceptions=True)
