"""Lossless puts off the event loop: one writer thread per bus, in publication order.

A Zenoh ``put`` with congestion control BLOCK waits while a subscriber's link is full (a slow or
stalled subscriber). Made on the event loop's thread, that wait stalled the whole agent: its
queries, its ``agents/<name>`` answers, its other subscriptions. The bus hands lossless puts to
this writer instead: the loop never waits, the writer thread waits for Zenoh, and messages go
out in the order the agent published them, across all its keys, as when the loop put them.

While a subscriber is stalled a backlog builds here. A producer that must not run ahead of its
subscribers (the body in lockstep) awaits :meth:`Writer.drained`: back-pressure as an awaitable.
"""

from __future__ import annotations

import asyncio
import logging
import queue
import threading
from typing import Protocol


class _Putter(Protocol):
    def put(self, payload: bytes) -> None: ...


class Writer:
    """Puts payloads on their publishers from one thread; counts what is still waiting."""

    def __init__(self, loop: asyncio.AbstractEventLoop, name: str, log: logging.Logger) -> None:
        self._loop = loop
        self._log = log
        self._queue: queue.SimpleQueue[tuple[_Putter, bytes] | None] = queue.SimpleQueue()
        self._queued = 0  # changed on the loop's thread only
        self._written = 0  # changed on the writer's thread only
        self._waiters: list[tuple[int, asyncio.Future[None]]] = []  # the loop's thread only
        self._notify = False  # the writer wakes waiters after each put while this is set
        self._thread = threading.Thread(target=self._run, name=f"{name}-writer", daemon=True)
        self._thread.start()

    @property
    def backlog(self) -> int:
        """Puts handed over and not made yet."""
        return self._queued - self._written

    def put(self, publisher: _Putter, payload: bytes) -> None:
        """Queue one put; never blocks. Call on the loop's thread."""
        self._queued += 1
        self._queue.put((publisher, payload))

    async def drained(self, limit: int = 0) -> None:
        """Return once at most ``limit`` puts are waiting."""
        while self.backlog > limit:
            future = self._loop.create_future()
            self._waiters.append((limit, future))
            self._notify = True
            self._wake()  # the writer may have caught up between the check and the flag
            await future

    async def close(self, timeout: float) -> None:
        """Let the backlog go out (up to ``timeout``), then stop the thread."""
        try:
            await asyncio.wait_for(self.drained(), timeout)
        except TimeoutError:
            self._log.warning("closing with %d lossless messages not sent: a subscriber is not reading",
                              self.backlog)
        self._queue.put(None)
        await asyncio.to_thread(self._thread.join, timeout)

    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            publisher, payload = item
            try:
                publisher.put(payload)
            except Exception:  # an undeclared publisher or a closed session: the bus is going away
                self._log.debug("put failed", exc_info=True)
            self._written += 1
            if self._notify:
                try:
                    self._loop.call_soon_threadsafe(self._wake)
                except RuntimeError:  # the loop is closed: nobody waits any more
                    return

    def _wake(self) -> None:
        waiting = []
        for limit, future in self._waiters:
            if future.done():
                continue
            if self.backlog <= limit:
                future.set_result(None)
            else:
                waiting.append((limit, future))
        self._waiters = waiting
        self._notify = bool(waiting)
