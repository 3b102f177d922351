"""A loopback Zenoh network for a test: a router on a free port, and a client that talks to agents on it.

Everything is real Zenoh on 127.0.0.1 with multicast scouting off, so tests of one machine never
see each other's systems. The client holds an unrestricted ``Bus`` (what ``cil status`` holds):
it publishes with each topic's own policy (congestion control BLOCK unless the topic is droppable,
an advanced publisher with a cache for durable ones), receives typed messages, calls services and
reads agents' info (their event loops' lag among it).
"""

from __future__ import annotations

import asyncio
import random
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Generic, TypeVar

from cil.runtime.agent import open_session
from cil.runtime.bus import Bus
from cil.runtime.config import ZenohSettings
from cil.runtime.schemas import AgentInfo, Empty, Message, RuntimeKeys, Service, Topic

M = TypeVar("M", bound=Message)
Req = TypeVar("Req", bound=Message)
Rep = TypeVar("Rep", bound=Message)


#: Where free ports are drawn from: below the OS's ephemeral range (ports it hands out for port 0
#: and as the local end of outgoing connections), down to here.
FREE_PORTS_FROM = 10_000
_draw = random.Random()  # seeded by the OS: concurrent test processes draw different ports


def ephemeral_ports() -> tuple[int, int]:
    """The OS's ephemeral port range (Linux's ``ip_local_port_range``; IANA's elsewhere)."""
    try:
        low, high = Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()
        return int(low), int(high)
    except (OSError, ValueError):
        return 49152, 65535


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` (a loopback address: 127.0.0.2 stands for a second site) that nothing
    listens on now, drawn below the ephemeral range. One the OS picked for port 0 could be taken
    before the test's router binds it, by another listener on port 0 (each agent's Zenoh peer
    listener is one) or as the local end of an outgoing connection: CI saw "Address already in use"
    so, with dozens of Zenoh sessions around it."""
    high = ephemeral_ports()[0]
    for _ in range(200):
        port = _draw.randrange(FREE_PORTS_FROM, high)
        with socket.socket() as sock:
            try:
                sock.bind((host, port))
            except OSError:
                continue  # in use, or in TIME_WAIT
            return port
    with socket.socket() as sock:  # no free port below the range: the OS's pick
        sock.bind((host, 0))
        return sock.getsockname()[1]


def free_endpoint() -> str:
    """``tcp/127.0.0.1:<free port>``: where a test's router (or ``cil launch``) may listen."""
    return f"tcp/127.0.0.1:{free_port()}"


async def eventually(predicate: Callable[[], object], timeout: float = 10.0, what: str = "condition") -> None:
    """Wait until ``predicate()`` is true, checking every 20 ms; fail with ``what`` after ``timeout`` s.

    ``await eventually(lambda: len(seen) == 3, what="three pongs")``
    """
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while not predicate():
        if loop.time() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        await asyncio.sleep(0.02)


class Router:
    """A Zenoh router on ``endpoint`` (default: a free loopback port) for one test's agents.

    ``settings()`` is what an agent or client connecting to it uses; ``namespace`` is the key
    namespace the kit's agents and client use unless told another. Close it (the ``cil_router``
    fixture does) after everything connected to it.
    """

    def __init__(self, endpoint: str | None = None, namespace: str = "test") -> None:
        self.endpoint = endpoint or free_endpoint()
        self.namespace = namespace
        self.session = open_session(ZenohSettings(mode="router", listen=[self.endpoint]))

    def settings(self, **changes: object) -> ZenohSettings:
        """Zenoh settings of a peer linked to this router (``changes``: fields to override, e.g. ``mode="client"``)."""
        return ZenohSettings(connect=[self.endpoint]).model_copy(update=changes)

    def close(self) -> None:
        self.session.close()


class Inbox(Generic[M]):
    """The messages of one subscription, in arrival order, decoded to the topic's type.

    Subscribe before what you wait for is published: ``inbox = client.subscribe(PONG)``, act, then
    ``await inbox.next()`` or ``await inbox.until(lambda m: m.n == 3)``; ``inbox.messages`` holds all.
    """

    def __init__(self, topic: Topic[M]) -> None:
        self.topic = topic
        self.messages: list[M] = []
        self._read = 0
        self._arrived = asyncio.Event()

    async def _on_message(self, message: M) -> None:
        self.messages.append(message)
        self._arrived.set()

    async def _wait(self, ready: Callable[[], M | None], timeout: float, what: str) -> M:
        deadline = time.monotonic() + timeout
        while (found := ready()) is None:
            self._arrived.clear()
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"{what} on {self.topic.suffix} did not come within {timeout} s "
                                     f"({len(self.messages)} received: {self._tail()})")
            try:
                await asyncio.wait_for(self._arrived.wait(), left)
            except TimeoutError:
                pass
        return found

    def _tail(self) -> str:
        return ", ".join(m.model_dump_json()[:200] for m in self.messages[-3:]) or "none"

    async def next(self, timeout: float = 10.0) -> M:
        """The next message that ``next`` has not returned yet (waiting for it up to ``timeout`` s)."""

        def unread() -> M | None:
            if self._read < len(self.messages):
                self._read += 1
                return self.messages[self._read - 1]
            return None

        return await self._wait(unread, timeout, f"message {self._read + 1}")

    async def until(self, predicate: Callable[[M], bool], timeout: float = 10.0, what: str = "a matching message") -> M:
        """The first message, received already or to come, for which ``predicate`` holds."""
        return await self._wait(lambda: next((m for m in self.messages if predicate(m)), None), timeout, what)


class Client:
    """A test's own node on the router's network: publish, receive, call, ask agents who they are.

    Made by the ``cil_client`` fixture (namespace: the router's), or by hand for a system that
    ``cil launch`` runs: ``Client(ZenohSettings(connect=[endpoint]), "mynamespace")``; close it after.
    """

    def __init__(self, settings: ZenohSettings, namespace: str, name: str = "test-client") -> None:
        self.namespace = namespace
        self.session = open_session(settings)
        #: the client's bus, unrestricted (a tool's): for what the methods here do not cover
        self.bus = Bus(self.session, namespace, name)

    def publish(self, topic: Topic[M], message: M, **key_fields: str) -> None:
        """Send ``message`` on ``topic`` (``key_fields`` fill its placeholders), with the topic's
        policy; lossless messages go out in order from the bus's writer thread (``await drained()``)."""
        self.bus.publish(topic, message, **key_fields)

    async def drained(self) -> None:
        """Wait until every lossless message published so far has been put."""
        await self.bus.drained()

    def subscribe(self, topic: Topic[M], *, key: str | None = None) -> Inbox[M]:
        """Collect ``topic``'s messages (every key it covers, or ``key``) from now on; a durable
        topic's subscription first receives what its publishers' caches hold."""
        inbox: Inbox[M] = Inbox(topic)
        self.bus.subscribe(topic, inbox._on_message, key=key)
        return inbox

    async def subscribed(self, topic: Topic, timeout: float = 10.0, **key_fields: str) -> None:
        """Wait until a subscriber of ``topic``'s key is known to this client: a message published
        before then reaches nobody, unless the topic is durable."""
        key = topic.key(self.namespace, **key_fields)
        await _matched(self.session.declare_publisher(key), timeout, f"nothing subscribes to {key}")

    async def served(self, service: Service, timeout: float = 10.0, namespace: str | None = None,
                     **key_fields: str) -> None:
        """Wait until something serving ``service``'s key is known to this client (an agent just up
        may not have reached it yet)."""
        key = service.key(namespace or self.namespace, **key_fields)
        await _matched(self.session.declare_querier(key), timeout, f"nothing serves {key}")

    async def call(self, service: Service[Req, Rep], request: Req, *, timeout: float = 5.0,
                   namespace: str | None = None, **key_fields: str) -> Rep:
        """Ask ``service`` once something serves it (both within ``timeout``); the decoded reply,
        ``RequestError`` on an error reply or silence."""
        await self.served(service, timeout, namespace, **key_fields)
        return await self.bus.request(service, request, timeout=timeout, namespace=namespace, **key_fields)

    async def wait_up(self, *names: str, timeout: float = 60.0, namespace: str | None = None) -> None:
        """Wait until agents ``names`` (of ``namespace``, default the client's) are up."""
        bus = self.bus if namespace is None else Bus(self.session, namespace, "test-client")
        deadline = time.monotonic() + timeout
        try:
            while not set(names) <= set(live := await bus.live_agents(timeout=1.0)):
                if time.monotonic() > deadline:
                    raise AssertionError(f"agents {sorted(set(names) - set(live))} of {bus.namespace} are not up "
                                         f"after {timeout} s (up: {live})")
                await asyncio.sleep(0.1)
        finally:
            if bus is not self.bus:
                await bus.close()

    async def info(self, agent: str, *, namespace: str | None = None, timeout: float = 5.0) -> AgentInfo:
        """What ``agent`` says about itself (``cil status``'s line), its loop lag among it."""
        return await self.call(RuntimeKeys.AGENT_INFO, Empty(), timeout=timeout, namespace=namespace, agent=agent)

    async def infos(self, namespaces: str = "**", timeout: float = 2.0) -> dict[str, AgentInfo]:
        """Every live agent's info, by ``<namespace>/<name>``, in the namespaces ``namespaces``
        matches (a key expression: default all)."""
        key = RuntimeKeys.AGENT_INFO.key(namespaces, agent="*")
        out = {}
        for reply in await self.bus.query(key, Empty(), timeout=timeout):
            if reply.ok is None:
                continue
            try:
                info = AgentInfo.model_validate_json(reply.ok.payload.to_bytes())
            except ValueError:  # not an agent's info (a key of another kind that matched)
                continue
            namespace = str(reply.ok.key_expr).rsplit("/", 2)[0]
            out[f"{namespace}/{info.name}"] = info
        return out

    async def close(self) -> None:
        await self.bus.close()
        await asyncio.to_thread(self.session.close)


async def _matched(entity, timeout: float, what: str) -> None:
    """Wait until a publisher's or querier's counterpart is known (its matching status); undeclare it."""
    try:
        deadline = time.monotonic() + timeout
        while not entity.matching_status.matching:
            if time.monotonic() > deadline:
                raise AssertionError(f"{what} after {timeout} s")
            await asyncio.sleep(0.02)
    finally:
        entity.undeclare()
