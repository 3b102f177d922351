"""A durable topic's late or restarted subscriber gets every cached sample, in order, once.

The race that made ``test_late_joining_memory_catches_up`` flaky is forced here, deterministically:
a second queryable on the publisher's cache key answers nothing and holds each query until the
test lets it end (a slow cache), so the test decides which query ends first and when a live sample
comes. zenoh.ext's own history then loses the whole history (first test); the bus's
``DurableSubscriber`` delivers all of it (second test). The ``Sequencer`` rule itself is checked
without Zenoh below.
"""

from __future__ import annotations

import json
import threading
import time

import pytest
import zenoh
import zenoh.ext

from cil.runtime.agent import open_session
from cil.runtime.bus import declare_topic_publisher
from cil.runtime.config import ZenohSettings
from cil.runtime.durable import DurableSubscriber, Sequencer, Step, source_of, source_selector
from cil.messages import Keys

pytestmark = pytest.mark.integration

KEY = Keys.DEMONSTRATIONS.key("durable")
SETTLE_S = 0.3  # lets messages already sent arrive; their order on the link does the rest
HEARTBEATS_S = 1.2  # more than two heartbeat periods (runtime.bus._HEARTBEAT_S)


# ---------------------------------------------------------------- the rule, without Zenoh
A, B = ("zid-a", 1), ("zid-b", 2)


def test_nothing_goes_out_while_joining_then_each_source_in_order_once():
    seq: Sequencer[str] = Sequencer()
    arrivals = [(A, 5), (A, 0), (B, 0), (A, 1), (A, 5), (A, 12), (None, 0), (B, 1), (A, 2), (A, 3), (A, 4)]
    for source, sn in arrivals:  # two catch-up streams and live samples, interleaved
        assert seq.offer(source, sn, f"{source}:{sn}") == Step()
    step = seq.joined()
    assert step.fetch == []
    assert step.deliver == [f"{A}:{n}" for n in (0, 1, 2, 3, 4, 5, 12)] + [f"{B}:0", f"{B}:1", "None:0"]
    assert seq.offer(A, 3, "copy") == Step()  # a heartbeat query bringing the history again
    assert seq.offer(A, 13, "live") == Step(["live"])
    assert seq.offer(None, 0, "plain") == Step(["plain"])


def test_a_source_first_seen_past_zero_waits_for_its_cache():
    seq: Sequencer[int] = Sequencer()
    seq.joined()
    assert seq.offer(A, 3, 3) == Step(fetch=[(A, 2)])  # published before its route to us was known
    assert seq.offer(A, 4, 4) == Step()  # waits with it
    for sn in (0, 1, 2):
        assert seq.offer(A, sn, sn) == Step()  # the cache's answer
    assert seq.fetched(A) == Step([0, 1, 2, 3, 4])
    assert seq.offer(A, 5, 5) == Step([5])
    assert seq.offer(B, 0, 0) == Step([0])  # a new source from its first sample: nothing to ask


def test_a_source_the_catch_up_brought_from_past_zero_asks_for_the_rest_and_a_silent_cache_releases_it():
    seq: Sequencer[int] = Sequencer()
    seq.offer(A, 7, 7)
    seq.offer(A, 8, 8)
    seq.offer(B, 0, 0)
    assert seq.joined() == Step([0], fetch=[(A, 6)])
    assert seq.fetched(A) == Step([7, 8])  # its cache had nothing older (evicted): what there is, in order


# ---------------------------------------------------------------- the race, forced on real Zenoh
class SlowCache:
    """A queryable on a publisher's cache key that holds every query it gets until told to end it.

    A query with the ``probe`` parameter is answered at once instead: ``reaches`` uses it to wait
    until another session's queries are routed here (a declaration takes time to cross a loaded
    router, and a query sent before it has crossed never comes)."""

    PROBE = b"slow cache"

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self._key = key
        self._queries: list[zenoh.Query] = []
        self._arrived = threading.Condition()
        self._queryable = session.declare_queryable(key, self._hold)

    def _hold(self, query: zenoh.Query) -> None:
        if query.parameters.get("probe") is not None:
            query.reply(self._key, self.PROBE)
            query.drop()
            return
        with self._arrived:
            self._queries.append(query)
            self._arrived.notify_all()

    def query(self, key: str, timeout: float = 10.0) -> zenoh.Query:
        """The held query on ``key`` (waits for it to arrive)."""
        with self._arrived:
            assert self._arrived.wait_for(lambda: any(str(q.key_expr) == key for q in self._queries), timeout), \
                f"no query on {key}: {[str(q.selector) for q in self._queries]}"
            return next(q for q in self._queries if str(q.key_expr) == key)

    def reaches(self, session: zenoh.Session, timeout: float = 10.0) -> None:
        """Waits until ``session``'s queries on the cache key reach this queryable."""
        deadline = time.monotonic() + timeout
        while not any(r.ok is not None and r.ok.payload.to_bytes() == self.PROBE
                      for r in session.get(f"{self._key}?probe", timeout=1)):
            assert time.monotonic() < deadline, f"{self._key}'s slow cache is not reached in {timeout} s"
            time.sleep(0.05)

    def close(self) -> None:
        for query in self._queries:
            query.drop()
        self._queryable.undeclare()


@pytest.fixture
def network(endpoint):
    """A router, the publisher's session with a durable publisher that has put 0..11 and a slow
    second cache on its key, and the late subscriber's session."""
    router = open_session(ZenohSettings(mode="router", listen=[endpoint]))
    publisher_session = open_session(ZenohSettings(connect=[endpoint]))
    subscriber_session = open_session(ZenohSettings(connect=[endpoint]))
    publisher = declare_topic_publisher(publisher_session, Keys.DEMONSTRATIONS, KEY)
    for n in range(12):
        publisher.put(json.dumps({"n": n}))
    source = publisher.id
    slow = SlowCache(publisher_session, f"{KEY}/@adv/pub/{source.zid}/{source.eid}/_")
    slow.reaches(subscriber_session)
    try:
        yield publisher, slow, subscriber_session
    finally:
        slow.close()
        publisher.undeclare()
        for session in (subscriber_session, publisher_session, router):
            session.close()


def numbers(samples: list[zenoh.Sample]) -> list[int]:
    return [json.loads(s.payload.to_bytes())["n"] for s in samples]


def wait_until(predicate, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def test_zenoh_ext_history_drops_what_it_buffered_when_a_publishers_query_outlives_the_history_query(network):
    """Why the bus does not use zenoh.ext's history (the settings it had, zenoh-ext 1.10). The history
    query ends first; the publisher's own query (late-publisher detection) is still out, so the
    buffered history is not flushed; the next sample (here a live one) is taken as the first and
    the 12 buffered ones are dropped as older copies. If an upgrade makes this fail, zenoh.ext fixed
    the race (see runtime/durable.py)."""
    publisher, slow, session = network
    got: list[zenoh.Sample] = []
    subscriber = zenoh.ext.declare_advanced_subscriber(
        session, KEY, got.append, subscriber_detection=True,
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=Keys.DEMONSTRATIONS.depth),
        recovery=zenoh.ext.RecoveryConfig(heartbeat=True))
    try:
        history = slow.query(f"{KEY}/@adv/**")
        own = slow.query(f"{KEY}/@adv/pub/{publisher.id.zid}/{publisher.id.eid}/_")
        time.sleep(SETTLE_S)  # the real cache's answers to both are in, buffered
        history.drop()
        time.sleep(SETTLE_S)
        publisher.put(json.dumps({"n": 12}))
        wait_until(lambda: got)
        own.drop()
        time.sleep(HEARTBEATS_S)
        assert numbers(got) == [12]
    finally:
        subscriber.undeclare()


def test_durable_subscriber_gets_the_whole_history_then_live_in_order_once(network):
    """The same adversity for the bus's subscriber: its catch-up is slow to end and a live sample
    comes meanwhile; then zenoh.ext's heartbeat query brings the history a second time."""
    publisher, slow, session = network
    got: list[zenoh.Sample] = []
    subscriber = DurableSubscriber(session, KEY, got.append, depth=Keys.DEMONSTRATIONS.depth)
    try:
        catch_up = slow.query(f"{KEY}/@adv/pub/**")
        time.sleep(SETTLE_S)
        publisher.put(json.dumps({"n": 12}))
        time.sleep(SETTLE_S)
        assert got == []  # everything waits for the catch-up to end
        catch_up.drop()
        wait_until(lambda: len(got) >= 13)
        time.sleep(HEARTBEATS_S)
        assert numbers(got) == list(range(13))
        # the query a source first seen past 0 sends reaches that source's cache
        source, sn = source_of(got[-1])
        assert sn == 12
        replies = session.get(source_selector(KEY, source, 4), accept_replies=zenoh.ReplyKeyExpr.ANY,
                              consolidation=zenoh.ConsolidationMode.NONE, timeout=5)
        assert [source_of(r.ok)[1] for r in replies if r.ok is not None] == [0, 1, 2, 3, 4]
    finally:
        subscriber.undeclare()
