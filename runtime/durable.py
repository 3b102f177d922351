"""A durable topic's subscriber: every sample its publishers' caches still hold, in order, then live.

Why not zenoh.ext's history alone: an ``AdvancedSubscriber`` declared with
``HistoryConfig(detect_late_publishers=True)`` asks twice at once when it joins: a history query
to every cache and, for each publisher whose liveliness token it already sees, a query to that
publisher's cache. While the first is out it buffers; when it ends it flushes each publisher's
samples *unless that publisher's own query is still out*. The next sample of that publisher
(the rest of its query's replies, or a live one) is then taken as the first ever: it is delivered,
and every buffered sample with a lower sequence number is dropped as a duplicate. Under CPU load
the history query's end lands in the middle of the other query's replies: a late-joining memory
lost the first demonstrations it should have learned (zenoh-ext 1.10; tests/test_runtime_durable.py
forces it). A heartbeat query, or a live sample that starts a recovery query during the history
query, opens the same window.

So the zenoh.ext subscriber here keeps only what has no such race, heartbeat recovery of gaps in
the live stream (``RecoveryConfig(heartbeat=True)``, no ``history``), and this module does the
catch-up itself with one rule per publisher (source): samples are handed on in increasing
sequence number, each once; while a catch-up that concerns a source is out, its samples wait.

- On joining: one query to every cache (``<key>/@adv/pub/**?_max=depth``). Everything that
  arrives before it ends waits, live samples included, and then goes out per source in order.
- A source first seen with a sequence number above 0 (it published before its route to us was
  known, or the catch-up missed it): its cache is asked for what came before
  (``<key>/@adv/pub/<zid>/<eid>/**?_sn=..n-1``); that source's samples wait for the answer.
- A sample at or below the last one handed on from its source is a copy (the zenoh.ext heartbeat
  query asks again for what the catch-up brought): dropped.

``Sequencer`` is that rule, pure; ``DurableSubscriber`` is the Zenoh shell around it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import zenoh
import zenoh.ext

T = TypeVar("T")
Source = Hashable

#: how long a catch-up waits for a cache (zenoh.ext's own query timeout)
CATCH_UP_TIMEOUT_S = 10.0


@dataclass
class Step(Generic[T]):
    """What one event lets through (in this order) and the sources whose caches must be asked:
    ``(source, last)`` asks for every sample up to sequence number ``last``."""

    deliver: list[T] = field(default_factory=list)
    fetch: list[tuple[Source, int]] = field(default_factory=list)


class Sequencer(Generic[T]):
    """Per-source order and de-duplication of sequenced samples while catch-ups are out.

    Not thread-safe: the shell calls it under one lock. Starts in the joining catch-up.
    """

    def __init__(self) -> None:
        self._joining = True
        self._last: dict[Source, int] = {}  # the last sequence number handed on, per source
        self._held: dict[Source, dict[int, T]] = {}  # waiting for a catch-up, by sequence number
        self._fetching: set[Source] = set()
        self._unsequenced: list[T] = []  # samples with no source (a plain publisher), held while joining

    def offer(self, source: Source | None, sn: int, item: T) -> Step[T]:
        """A sample from a subscription or a catch-up reply."""
        if source is None:
            if self._joining:
                self._unsequenced.append(item)
                return Step()
            return Step([item])
        last = self._last.get(source)
        if last is not None and sn <= last:
            return Step()  # a copy of one handed on already
        if self._joining or source in self._fetching:
            self._held.setdefault(source, {}).setdefault(sn, item)
            return Step()
        if last is None and sn > 0:  # what this source published before may still be in its cache
            self._held[source] = {sn: item}
            self._fetching.add(source)
            return Step(fetch=[(source, sn - 1)])
        self._last[source] = sn
        return Step([item])

    def joined(self) -> Step[T]:
        """The joining catch-up ended: hand on what it brought, per source in order; a source
        whose oldest sample is above 0 asks its own cache for the rest first."""
        self._joining = False
        step: Step[T] = Step()
        for source in list(self._held):
            oldest = min(self._held[source])
            if source not in self._last and oldest > 0:
                self._fetching.add(source)
                step.fetch.append((source, oldest - 1))
            else:
                step.deliver.extend(self._release(source))
        step.deliver.extend(self._unsequenced)
        self._unsequenced.clear()
        return step

    def fetched(self, source: Source) -> Step[T]:
        """A source's catch-up ended (answered or timed out): hand on what it holds, in order."""
        self._fetching.discard(source)
        return Step(self._release(source))

    def _release(self, source: Source) -> list[T]:
        held = self._held.pop(source, {})
        last = self._last.get(source, -1)
        out = [held[sn] for sn in sorted(held) if sn > last]
        if out:
            self._last[source] = max(held)
        return out


def source_of(sample: zenoh.Sample) -> tuple[Source | None, int]:
    """(publisher, sequence number) of a sample; (None, 0) when it carries none."""
    info = sample.source_info
    if info is None:
        return None, 0
    return (str(info.source_id.zid), int(info.source_id.eid)), int(info.source_sn)


def history_selector(key_expr: str, depth: int | None) -> str:
    """Every cache of a durable key: up to ``depth`` samples each, or all they hold."""
    return f"{key_expr}/@adv/pub/**" + (f"?_max={depth}" if depth is not None else "")


def source_selector(key_expr: str, source: Source, last: int) -> str:
    """One publisher's cache, its samples up to sequence number ``last``."""
    zid, eid = source  # type: ignore[misc]
    return f"{key_expr}/@adv/pub/{zid}/{eid}/**?_sn=..{last}"


class DurableSubscriber:
    """Subscribes ``key_expr`` and calls ``deliver(sample)`` per ``Sequencer``'s rule; ``depth``
    bounds the joining catch-up per cache (None: all it holds).

    ``deliver`` runs on a Python thread of zenoh-python's, one call at a time; it may block (a
    lossless queue that is full): the samples behind it wait.
    """

    def __init__(self, session: zenoh.Session, key_expr: str, deliver: Callable[[zenoh.Sample], None], *,
                 depth: int | None, timeout: float = CATCH_UP_TIMEOUT_S) -> None:
        self._session = session
        self._key_expr = key_expr
        self._key = zenoh.KeyExpr(key_expr)
        self._deliver = deliver
        self._timeout = timeout
        self._lock = threading.RLock()  # re-entered should zenoh end a query inside get()
        self._sequencer: Sequencer[zenoh.Sample] = Sequencer()
        self._closed = False
        self._subscriber = zenoh.ext.declare_advanced_subscriber(
            session, key_expr, zenoh.handlers.Callback(self._on_sample, indirect=True), subscriber_detection=True,
            recovery=zenoh.ext.RecoveryConfig(heartbeat=True))
        with self._lock:
            self._ask(history_selector(key_expr, depth), self._sequencer.joined)

    def undeclare(self) -> None:
        # not under the lock: a ``deliver`` blocked on a full queue holds it until its consumer reads
        self._closed = True
        self._subscriber.undeclare()

    def _on_sample(self, sample: zenoh.Sample) -> None:
        source, sn = source_of(sample)
        with self._lock:
            self._apply(self._sequencer.offer(source, sn, sample))

    def _apply(self, step: Step[zenoh.Sample]) -> None:
        """Under the lock: hand on, then start the catch-ups the step asks for."""
        if self._closed:
            return
        for sample in step.deliver:
            self._deliver(sample)
        for source, last in step.fetch:
            self._ask(source_selector(self._key_expr, source, last),
                      lambda source=source: self._sequencer.fetched(source))

    def _ask(self, selector: str, finish: Callable[[], Step[zenoh.Sample]]) -> None:
        """Query caches; every reply is offered like a sample, ``finish`` runs when the query ends."""

        def reply(answer: zenoh.Reply) -> None:
            sample = answer.ok
            if sample is not None and self._key.intersects(sample.key_expr):
                self._on_sample(sample)

        def done() -> None:
            with self._lock:
                self._apply(finish())

        try:
            self._session.get(selector, zenoh.handlers.Callback(reply, done, indirect=True),
                              target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE,
                              accept_replies=zenoh.ReplyKeyExpr.ANY, timeout=self._timeout)
        except zenoh.ZError:  # the session is closing: nothing more will come
            self._apply(finish())
