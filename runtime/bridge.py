"""Zenoh -> asyncio: samples cross from Zenoh's threads to the agent's event loop, in order.

Zenoh calls subscriber and queryable callbacks on its own threads. A ``Bridge`` is the only
thing those callbacks touch: ``push`` appends to a bounded buffer under a lock and wakes the
loop only when the buffer goes from empty to non-empty, so a burst of samples costs one
``call_soon_threadsafe``, not one per sample. A single consumer task drains the buffer and
awaits the handler for each item in arrival order.

Two policies (see ``runtime.schemas.Delivery``): LATEST drops the oldest buffered item when
full and counts it in ``dropped``; LOSSLESS makes the Zenoh thread wait for room, which backs
up into Zenoh's own flow control instead of losing data.
"""

from __future__ import annotations

import asyncio
import threading
from collections import deque
from collections.abc import Awaitable, Callable
from typing import Generic, TypeVar

from cil.runtime.schemas import Delivery

T = TypeVar("T")

_WAIT_SLICE_S = 0.05  # a blocked producer re-checks for shutdown this often
#: A pump hands the loop back after this long in one batch: a burst of large samples whose
#: handlers never suspend would otherwise hold the loop (queries, other topics) for the whole
#: burst (300 samples of 64 kB: over 100 ms).
_PUMP_SLICE_S = 0.005


class BridgeClosed(Exception):
    """The bridge was closed: its agent is shutting down."""


class Bridge(Generic[T]):
    """A bounded, ordered hand-off from any thread to one asyncio consumer."""

    def __init__(self, loop: asyncio.AbstractEventLoop, delivery: Delivery, depth: int) -> None:
        if depth < 1:
            raise ValueError(f"depth must be >= 1, got {depth}")
        self._loop = loop
        self._delivery = delivery
        self._depth = depth
        self._items: deque[T] = deque()
        self._lock = threading.Lock()
        self._room = threading.Condition(self._lock)
        self._wakeup = asyncio.Event()
        self._closed = False
        self.dropped = 0

    # ---- producer side (any thread)
    def push(self, item: T) -> None:
        with self._lock:
            if self._closed:
                return
            if len(self._items) >= self._depth:
                if self._delivery is Delivery.LATEST:
                    self._items.popleft()
                    self.dropped += 1
                else:
                    while len(self._items) >= self._depth and not self._closed:
                        self._room.wait(_WAIT_SLICE_S)
                    if self._closed:
                        return
            was_empty = not self._items
            self._items.append(item)
        if was_empty:
            try:
                self._loop.call_soon_threadsafe(self._wakeup.set)
            except RuntimeError:  # loop already closed: the agent is gone
                pass

    # ---- consumer side (the loop)
    async def _next_batch(self) -> list[T]:
        while True:
            with self._lock:
                if self._items:
                    batch = list(self._items)
                    self._items.clear()
                    self._room.notify_all()
                    self._wakeup.clear()
                    return batch
                if self._closed:
                    raise BridgeClosed
                self._wakeup.clear()
            await self._wakeup.wait()

    async def pump(self, handle: Callable[[T], Awaitable[None] | None],
                   on_error: Callable[[T, Exception], None] | None = None) -> None:
        """Feed every item to ``handle`` in order until the bridge closes.

        ``handle`` returns the work to await for the item (or None: nothing to do); an exception
        from that work goes to ``on_error`` when given. Awaiting the handler's own coroutine,
        with no wrapper coroutine per item, is measurably cheaper at 100k+ items/s.
        """
        clock = self._loop.time
        try:
            while True:
                slice_end = clock() + _PUMP_SLICE_S
                for item in await self._next_batch():
                    if clock() > slice_end:
                        await asyncio.sleep(0)
                        slice_end = clock() + _PUMP_SLICE_S
                    work = handle(item)
                    if work is None:
                        continue
                    if on_error is None:
                        await work
                        continue
                    try:
                        await work
                    except Exception as exc:
                        on_error(item, exc)
        except BridgeClosed:
            return

    def close(self) -> None:
        """Stop accepting items and release any producer waiting for room."""
        with self._lock:
            self._closed = True
            self._room.notify_all()
        try:
            self._loop.call_soon_threadsafe(self._wakeup.set)
        except RuntimeError:
            pass
