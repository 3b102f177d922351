"""How late an agent's event loop runs what is due: a probe every agent keeps while it is up.

One callback held too long (a blocking call, a computation on the loop, a thread holding the
GIL) delays every message, query and liveliness answer of the agents on that loop. Nothing here
patches asyncio: a periodic callback asks to run at a known time (``loop.call_at``) and records
how much later it ran, which is exactly the delay anything else due then suffered. The figures
(median, 99th percentile, worst, number of samples) are served in the agent's ``AgentInfo``
(``cil status``, ``cil.testing``); the tests whose point is responsiveness assert on them.

The lags go into a fixed histogram: log-spaced buckets, four per octave from 0.25 ms to about
a minute (a percentile is reported as its bucket's upper bound, at most 19 % high, and never
above the exact maximum). Recording a tick increments one counter; nothing grows with time.

``LagHistogram`` is the arithmetic, pure; ``LagProbe`` is the asyncio shell around it.
"""

from __future__ import annotations

import asyncio
import math

from cil.runtime.schemas import LoopLag

#: How often the probe asks to run. Any stall longer than this meets a tick, so every one that
#: matters to a 100 ms answer is seen; twenty callbacks a second cost a loop about 0.1 ms.
PERIOD_S = 0.05

_FIRST_MS = 0.25  # upper bound of the first bucket: below what a loop's timer resolution shows
_PER_OCTAVE = 4
_BUCKETS = 2 + _PER_OCTAVE * 18  # up to 0.25 ms * 2**18 = 65 s; anything longer counts in the last one


def _upper_ms(bucket: int) -> float:
    return math.inf if bucket == _BUCKETS - 1 else _FIRST_MS * 2 ** (bucket / _PER_OCTAVE)


class LagHistogram:
    """Counts of lags by log-spaced bucket, and the exact maximum."""

    def __init__(self) -> None:
        self.counts = [0] * _BUCKETS
        self.samples = 0
        self.max_ms = 0.0

    def add(self, lag_ms: float) -> None:
        if lag_ms < _FIRST_MS:
            bucket = 0
        else:
            bucket = min(_BUCKETS - 1, 1 + int(_PER_OCTAVE * math.log2(lag_ms / _FIRST_MS)))
        self.counts[bucket] += 1
        self.samples += 1
        if lag_ms > self.max_ms:
            self.max_ms = lag_ms

    def percentile_ms(self, q: float) -> float:
        """The lag that ``q`` (0-1) of the samples did not exceed, as its bucket's upper bound."""
        if not self.samples:
            return 0.0
        rank = max(1, math.ceil(q * self.samples))
        seen = 0
        for bucket, count in enumerate(self.counts):
            seen += count
            if seen >= rank:
                return min(_upper_ms(bucket), self.max_ms)
        return self.max_ms

    def figures(self, period_s: float) -> LoopLag:
        return LoopLag(samples=self.samples, p50_ms=round(self.percentile_ms(0.50), 3),
                       p99_ms=round(self.percentile_ms(0.99), 3), max_ms=round(self.max_ms, 3),
                       period_ms=period_s * 1000)


class LagProbe:
    """Runs on a loop from ``start`` to ``stop``, recording each tick's lateness."""

    def __init__(self, period_s: float = PERIOD_S) -> None:
        self.period_s = period_s
        self.histogram = LagHistogram()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._handle: asyncio.TimerHandle | None = None
        self._due = 0.0

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        """Tick at once (how soon the loop gets to it after the agent is up), then every period."""
        self._loop = loop
        self._schedule(0.0)

    def stop(self) -> None:
        if self._handle is not None:
            self._handle.cancel()
            self._handle = None

    def figures(self) -> LoopLag:
        return self.histogram.figures(self.period_s)

    def _schedule(self, delay_s: float) -> None:
        assert self._loop is not None
        self._due = self._loop.time() + delay_s
        self._handle = self._loop.call_at(self._due, self._tick)

    def _tick(self) -> None:
        assert self._loop is not None
        # the loop runs what is due within its clock resolution: a tick may come a hair early
        self.histogram.add(max(0.0, (self._loop.time() - self._due) * 1000))
        # the next tick is due a period after this one ran, not on a fixed grid: one long stall
        # is one late sample, not a burst of catching-up ticks
        self._schedule(self.period_s)
