"""Typed pub/sub, request/reply and refusal of bad payloads over real loopback Zenoh."""

from __future__ import annotations

import asyncio
import threading

import numpy as np
import pytest

from cil.runtime.agent import Agent, open_session
from cil.runtime.bridge import Bridge
from cil.runtime.bus import Bus, RequestError
from cil.runtime.graph import live_infos
from cil.runtime.interface import UndeclaredKeyError
from cil.messages import Keys
from cil.runtime.schemas import Delivery, Empty, ErrorReport, RuntimeKeys, Topic
from cil.runtime.wire import Image, NDArray
from tests.conftest import eventually
from tests.support.agents import ECHO, PING, PONG, EchoAgent, Ping, Sender

pytestmark = pytest.mark.integration


class Collector(Agent):
    """Records pongs and error reports it sees."""

    subscribes = (PONG, RuntimeKeys.ERRORS)

    async def setup(self) -> None:
        self.pongs: list[Ping] = []
        self.errors: list[ErrorReport] = []
        self.bus.subscribe(PONG, self._pong)
        self.bus.subscribe(RuntimeKeys.ERRORS, self._error)

    async def _pong(self, msg: Ping) -> None:
        self.pongs.append(msg)

    async def _error(self, msg: ErrorReport) -> None:
        self.errors.append(msg)


async def test_typed_pubsub_between_two_agents_in_order(agents):
    collector = await agents.start(Collector, "collector")
    await agents.start(EchoAgent, "echo", EchoAgent.Params(offset=10))
    sender = await agents.start(Sender, "sender")
    await asyncio.sleep(0.3)  # routes between the three sessions settle
    for n in range(200):
        sender.bus.publish(PING, Ping(n=n))
    await eventually(lambda: len(collector.pongs) >= 200, what="200 pongs")
    assert [p.n for p in collector.pongs] == [n + 10 for n in range(200)]


async def test_request_reply_and_error_reply(agents):
    await agents.start(EchoAgent, "echo", EchoAgent.Params(offset=5))
    sender = await agents.start(Sender, "sender")
    await asyncio.sleep(0.3)
    reply = await sender.bus.request(ECHO, Ping(n=1), agent="echo")
    assert (reply.n, reply.text) == (6, "echo")
    with pytest.raises(RequestError, match="asked to fail"):
        await sender.bus.request(ECHO, Ping(n=1, text="fail"), agent="echo")
    with pytest.raises(RequestError, match="no reply"):
        await sender.bus.request(ECHO, Ping(n=1), agent="nobody", timeout=0.5)


async def test_a_request_made_as_its_session_opens_finds_the_replier(agents):
    """A fresh peer's first query finds no replier until gossip has linked it to the replier's
    session, a few ms after it opens (a raw session's did 9 times in 10): the bus asks again rather
    than answer that nothing serves the key. The lesson agent's joiners met this in CI."""
    await agents.start(EchoAgent, "echo", EchoAgent.Params(offset=5))
    for n in range(10):
        session = await asyncio.to_thread(open_session, agents.settings())
        bus = Bus(session, agents.namespace, "fresh")
        try:
            reply = await bus.request(ECHO, Ping(n=n), agent="echo", timeout=3.0)
        finally:
            await bus.close()
            await asyncio.to_thread(session.close)
        assert reply.n == n + 5


async def test_the_infos_asked_as_a_session_opens_name_the_agents(agents):
    """The same race for the tools' catalog (`cil keys/echo/call --connect`): an empty answer is
    asked again until the timeout, so a fresh peer does not report that no agent is live."""
    await agents.start(EchoAgent, "echo")
    for _ in range(10):
        session = await asyncio.to_thread(open_session, agents.settings())
        try:
            infos = await asyncio.to_thread(live_infos, session, agents.namespace, 3.0)
        finally:
            await asyncio.to_thread(session.close)
        assert [info.name for info in infos] == ["echo"]


@pytest.mark.parametrize("payload", [
    b"\xff\xfe not json", b'{"version": 1, "n": "seven"}', b'{"version": 2, "n": 1}', b"", b'{"n": 1',
    b'{"version": 1, "n": 1, "extra": true}',
])
async def test_malformed_payload_is_refused_and_agent_keeps_serving(agents, payload):
    collector = await agents.start(Collector, "collector")
    await agents.start(EchoAgent, "echo")
    sender = await agents.start(Sender, "sender")
    await asyncio.sleep(0.3)
    sender.bus.session.put(PING.key("test"), payload)
    await eventually(lambda: collector.errors, what="an error report")
    report = collector.errors[0]
    assert report.agent == "echo" and report.key == PING.key("test") and report.error.startswith("invalid")
    # the bad query gets an error reply naming the problem
    replies = await sender.bus.query(ECHO.key("test", agent="echo"), payload, timeout=2)
    assert replies and replies[0].err is not None
    assert b"invalid" in replies[0].err.payload.to_bytes()
    # and the agent still answers
    sender.bus.publish(PING, Ping(n=41))
    await eventually(lambda: collector.pongs, what="a pong after the bad payload")
    assert collector.pongs[0].n == 42
    assert (await sender.bus.request(ECHO, Ping(n=1), agent="echo")).n == 2


async def test_liveliness_lists_agents(agents):
    await agents.start(EchoAgent, "echo-a")
    await agents.start(EchoAgent, "echo-b")
    sender = await agents.start(Sender, "sender")
    presence: list[tuple[str, bool]] = []

    async def on_presence(name: str, alive: bool) -> None:
        presence.append((name, alive))

    sender.bus.watch_agents(on_presence)
    # Peers link by gossip after they start: ask until both tokens are seen (a fixed 0.3 s settle
    # time lost that race under load), and then they must stay: never reported gone. (Under load
    # a second `get` has come back empty once while neither token went, so what "stay" means is
    # what the presence subscription says, not one more query.)
    seen: set[str] = set()
    deadline = asyncio.get_running_loop().time() + 20.0
    while not {"echo-a", "echo-b"} <= seen and asyncio.get_running_loop().time() < deadline:
        seen = set(await sender.bus.live_agents())
    assert {"echo-a", "echo-b"} <= seen
    await eventually(lambda: {("echo-a", True), ("echo-b", True)} <= set(presence), what="both seen present")
    await asyncio.sleep(1.0)
    assert not [name for name, alive in presence if not alive], presence


async def test_bus_refuses_what_the_class_does_not_declare(agents):
    sender = await agents.start(Sender, "sender")
    with pytest.raises(UndeclaredKeyError, match=r"publishes 'test/pong/\{agent\}'.*add .* to Sender.publishes"):
        sender.bus.publish(PONG, Ping(n=1), agent="x")
    with pytest.raises(UndeclaredKeyError, match="Sender.serves"):
        sender.bus.serve(ECHO, sender_echo, agent="sender")
    with pytest.raises(UndeclaredKeyError, match=r"subscribes 'memory/scores'.*add that topic to Sender.subscribes"):
        sender.bus.subscribe(Keys.SCORES, sender_echo)
    with pytest.raises(UndeclaredKeyError, match=r"calls 'memory/snapshot'.*add that service to Sender.calls"):
        await sender.bus.request(Keys.SNAPSHOT, Empty())
    sender.bus.publish(PING, Ping(n=1))  # declared: fine
    sender.bus.publish(RuntimeKeys.ERRORS, ErrorReport(agent="sender", key="k", error="e"), agent="sender")  # the runtime's


class ById(Agent):
    """Publishes on a key only its code can fill in (a demonstration id, say)."""

    publishes = (PONG, Topic("test/by-id/{id}", Ping, Delivery.LOSSLESS, 10, "per id"))


async def test_an_agents_publishers_are_declared_before_it_is_up(agents):
    """Where a key is known before the agent runs (no placeholder but its name), its publisher
    exists once the agent is up: no publication on the serving loop declares one."""
    agent = await agents.start(ById, "byid")
    declared = dict(agent.bus._publishers)
    assert set(declared) == {("test/pong/{agent}", "byid"), ("errors/{agent}", "byid")}
    agent.bus.publish(PONG, Ping(n=1), agent="byid")
    assert agent.bus._publishers == declared  # the publication used the one declared at start-up


async def sender_echo(request: Ping) -> Ping:
    return request


# ---------------------------------------------------------------- bridge and wire, without the network

async def test_bridge_latest_keeps_newest_and_counts_drops():
    bridge: Bridge[int] = Bridge(asyncio.get_running_loop(), Delivery.LATEST, 3)
    for i in range(10):
        bridge.push(i)
    seen: list[int] = []

    async def handle(item: int) -> None:
        seen.append(item)
        if len(seen) == 3:
            bridge.close()

    await asyncio.wait_for(bridge.pump(handle), 2)
    assert seen == [7, 8, 9] and bridge.dropped == 7


async def test_bridge_lossless_blocks_producer_and_loses_nothing():
    loop = asyncio.get_running_loop()
    bridge: Bridge[int] = Bridge(loop, Delivery.LOSSLESS, 4)
    producer = threading.Thread(target=lambda: [bridge.push(i) for i in range(500)])
    producer.start()
    seen: list[int] = []

    async def handle(item: int) -> None:
        seen.append(item)
        await asyncio.sleep(0)
        if len(seen) == 500:
            bridge.close()

    await asyncio.wait_for(bridge.pump(handle), 10)
    producer.join(2)
    assert seen == list(range(500)) and bridge.dropped == 0


def test_ndarray_and_image_round_trip():
    a = np.random.default_rng(0).normal(size=(17, 4))
    assert np.array_equal(NDArray.from_numpy(a).to_numpy(), a)
    img = np.random.default_rng(1).integers(0, 255, (12, 16, 3), dtype=np.uint8)
    wire = Image.model_validate_json(Image.from_bgr(img).model_dump_json())
    assert np.array_equal(wire.to_bgr(), img)
    with pytest.raises(ValueError, match="needs"):
        NDArray(dtype="float64", shape=(3, 4), data="AAAA")
    with pytest.raises(ValueError, match="bytes"):
        Image(width=4, height=4, encoding="bgr8", data="AAAA")
