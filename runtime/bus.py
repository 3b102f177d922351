"""Typed publish/subscribe and request/reply over one Zenoh session, for an asyncio loop.

``Bus`` is what an agent (or a command-line client such as ``cil status``) holds: it owns every
Zenoh declaration it makes and undeclares all of them in ``close``. Payloads are the JSON of
pydantic messages (``runtime.schemas``). A payload that fails to decode, or a handler that
raises, is logged and reported on ``<namespace>/errors/<agent>``; the bus keeps serving.
Lossless publications are put by a writer thread (``runtime.writer``): a slow subscriber makes
that thread wait, never the event loop.
"""

from __future__ import annotations

import asyncio
import logging
import string
import time
from collections.abc import Awaitable, Callable
from typing import Any, Protocol, TypeVar

import zenoh
import zenoh.ext
from pydantic import ValidationError

from cil.runtime.bridge import Bridge
from cil.runtime.durable import DurableSubscriber
from cil.runtime.interface import Interface, Role
from cil.runtime.schemas import Delivery, ErrorReport, Message, RuntimeKeys, Service, Topic
from cil.runtime.writer import Writer

M = TypeVar("M", bound=Message)
Req = TypeVar("Req", bound=Message)
Rep = TypeVar("Rep", bound=Message)

_JSON = zenoh.Encoding.APPLICATION_JSON
_EXCERPT = 120
_HEARTBEAT_S = 0.5  # durable publishers announce their last sequence number this often
_CLOSE_DRAIN_S = 2.0  # how long closing waits for lossless messages still queued
_MATCH_POLL_S = 0.02  # how often a tool waiting for a subscriber looks again
#: how long a request whose query found no replier asks again (at most half its timeout): a peer
#: reaches another peer's queryable by a direct link that gossip forms a few ms after either opens,
#: and a query before that finds nothing (a fresh peer's first query did 9 times in 10 at once,
#: none after 5 ms; zenoh 1.10, one router)
_ROUTE_SETTLE_S = 1.0


class RequestError(RuntimeError):
    """A request got an error reply, a reply that does not decode, or no reply in time."""


def _excerpt(payload: bytes) -> str:
    return payload[:_EXCERPT].decode("utf-8", errors="replace")


class Bus:
    """One agent's view of the Zenoh network, bound to its event loop."""

    def __init__(self, session: zenoh.Session, namespace: str, agent: str,
                 loop: asyncio.AbstractEventLoop | None = None, interface: Interface | None = None) -> None:
        self.session = session
        #: an agent's declared keys: anything else is refused (None: a tool, unrestricted)
        self.interface = interface
        self.namespace = namespace
        self.agent = agent
        self.log = logging.getLogger(f"cil.agent.{agent}")
        self._loop = loop or asyncio.get_running_loop()
        self._declared: list[Any] = []
        self._bridges: list[Bridge] = []
        self._pumps: list[asyncio.Task] = []
        self._publishers: dict[object, zenoh.Publisher | zenoh.ext.AdvancedPublisher] = {}
        #: an agent's writer starts now, with the agent (starting a thread took 50 ms and more on a
        #: loaded machine, on the loop); a tool's with its first lossless publication
        self._writer: Writer | None = Writer(self._loop, agent, self.log) if interface is not None else None
        self._closed = False

    def _check(self, role: Role, entry: Topic | Service) -> None:
        if self.interface is not None:
            self.interface.check(role, entry, self.agent)

    # ------------------------------------------------------------------ publish
    def publish(self, topic: Topic[M], message: M, **key_fields: str) -> None:
        """Send ``message`` on ``topic``; only ``droppable`` topics drop samples under congestion.

        Never blocks: a lossless message is queued for the writer thread, in order (see
        :meth:`drained` to wait for a slow subscriber); a droppable one is put at once.
        """
        if not isinstance(message, topic.message):
            raise TypeError(f"{topic.suffix} carries {topic.message.__name__}, got {type(message).__name__}")
        publisher = self._publishers.get(_publisher_key(topic, key_fields))
        if publisher is None:
            publisher = self._add_publisher(topic, key_fields)
        # pydantic-core's serializer directly: what model_dump_json does, 0.5 us less per message
        payload = message.__pydantic_serializer__.to_json(message)
        if topic.droppable:
            publisher.put(payload)
            return
        if self._writer is None:
            self._writer = Writer(self._loop, self.agent, self.log)
        self._writer.put(publisher, payload)

    async def drained(self, limit: int = 0) -> None:
        """Wait until at most ``limit`` lossless messages are still queued (back-pressure for a
        producer that must not run ahead of its slowest subscriber)."""
        if self._writer is not None:
            await self._writer.drained(limit)

    def declare_publishers(self) -> None:
        """Declare now the publisher of each topic the agent's class declares whose key is known
        before it runs: no placeholder but ``{agent}``, filled with the agent's name. An agent's
        start-up does this, before it counts as up: a declaration on a serving loop held it
        0.22 s on a busy machine (the responder's first face). Other keys are declared by their
        first publication."""
        for topic in self.interface.publishes if self.interface is not None else ():
            fields = {name: self.agent for name in _placeholders(topic.suffix)}
            if set(fields) <= {"agent"}:
                self._add_publisher(topic, fields)

    def _add_publisher(self, topic: Topic, key_fields: dict[str, str]):
        self._check("publishes", topic)
        publisher = declare_topic_publisher(self.session, topic, topic.key(self.namespace, **key_fields))
        self._publishers[_publisher_key(topic, key_fields)] = publisher
        return publisher

    # ------------------------------------------------------------------ subscribe
    def subscribe(self, topic: Topic[M], handler: Callable[[M], Awaitable[None]], *,
                  delivery: Delivery | None = None, depth: int | None = None, key: str | None = None) -> None:
        """Call ``handler`` for every decoded message on ``topic``, in order, on this loop.

        ``delivery``/``depth`` override the topic's default queue policy (for example a
        segmenter needs every joint state, not just the latest). ``key`` overrides the key
        expression (default: the topic's key with placeholders as ``*``).
        """
        self._check("subscribes", topic)
        key_expr = key or topic.pattern(self.namespace)
        bridge: Bridge[zenoh.Sample] = Bridge(self._loop, delivery or topic.delivery, depth or topic.depth)

        # pydantic-core's validator directly: what model_validate_json does, ~0.9 us less per
        # message, a quarter of the cost of decoding a joint state (benchmarks/bus.py)
        validate_json = topic.message.__pydantic_validator__.validate_json

        def decode(sample: zenoh.Sample) -> Awaitable[None] | None:
            """The handler's coroutine for a sample, or None when the payload is refused."""
            payload = sample.payload.to_bytes()
            try:
                message = validate_json(payload)
            except ValidationError as exc:
                self.report_error(str(sample.key_expr), _summarise(exc), payload)
                return None
            return handler(message)

        def failed(sample: zenoh.Sample, exc: Exception) -> None:
            payload = sample.payload.to_bytes()
            if isinstance(exc, ValueError):  # the handler refused what the message says
                self.report_error(str(sample.key_expr), f"refused: {exc}", payload)
            else:  # a bug; it must not kill the agent either
                self.log.error("handler for %s failed", sample.key_expr, exc_info=exc)
                self.report_error(str(sample.key_expr), f"handler failed: {exc!r}", payload)

        self._start(bridge, decode, failed)
        if topic.durable:  # recover what was published before we (re)joined, and any gap, in order
            self._declared.append(DurableSubscriber(self.session, key_expr, bridge.push, depth=topic.depth))
        else:
            self._declared.append(self.session.declare_subscriber(key_expr, _callback(bridge)))

    # ------------------------------------------------------------------ serve
    def serve(self, service: Service[Req, Rep], handler: Callable[[Req], Awaitable[Rep]], **key_fields: str) -> None:
        """Answer queries on ``service`` with ``handler``; bad requests get an error reply."""
        self._check("serves", service)
        key_expr = service.key(self.namespace, **key_fields)
        bridge: Bridge[zenoh.Query] = Bridge(self._loop, Delivery.LOSSLESS, 1024)

        async def answer(query: zenoh.Query) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            try:
                try:
                    request = service.request.model_validate_json(payload or b"{}")
                except ValidationError as exc:
                    error = self.report_error(key_expr, _summarise(exc), payload)
                    query.reply_err(error.model_dump_json(), encoding=_JSON)
                    return
                try:
                    reply = await handler(request)
                except Exception as exc:
                    if not isinstance(exc, ValueError):
                        self.log.exception("service %s failed", key_expr)
                    reason = f"refused: {exc}" if isinstance(exc, ValueError) else f"handler failed: {exc!r}"
                    query.reply_err(self.report_error(key_expr, reason, payload).model_dump_json(), encoding=_JSON)
                    return
                query.reply(key_expr, reply.model_dump_json(), encoding=_JSON)
            finally:
                query.drop()

        self._start(bridge, answer)
        self._declared.append(self.session.declare_queryable(key_expr, _callback(bridge)))

    # ------------------------------------------------------------------ request
    async def request(self, service: Service[Req, Rep], request: Req, *, timeout: float = 5.0,
                      namespace: str | None = None, **key_fields: str) -> Rep:
        """Ask one replier (in ``namespace``, default this bus's: another robot on the network);
        raise ``RequestError`` on an error reply or silence.

        A query that finds no replier is asked again for up to a second (``_ROUTE_SETTLE_S``), so a
        request made as its session or its replier has just opened does not take "nothing serves it"
        from a link still forming for an answer.
        """
        self._check("calls", service)
        key_expr = service.key(namespace or self.namespace, **key_fields)
        asked = time.monotonic()
        settled = asked + min(_ROUTE_SETTLE_S, timeout / 2)
        while True:
            started = time.monotonic()
            left = timeout - (started - asked)
            replies = await self.query(key_expr, request, timeout=left)
            ended = time.monotonic()
            found_none = ended - started < left / 2  # Zenoh knew of no replier: the query ended at once
            if replies or not found_none or ended >= settled:
                break
            await asyncio.sleep(_MATCH_POLL_S)
        if not replies:
            if found_none:
                raise RequestError(f"no reply on {key_expr}: nothing serves it on the network reached (asked for "
                                   f"{ended - asked:.1f} s; is its agent running, and its router linked?)")
            raise RequestError(f"no reply on {key_expr} within {timeout} s (is its agent running?)")
        return self._decode_reply(service, key_expr, replies[0])

    async def request_all(self, service: Service[Req, Rep], request: Req, key_expr: str, *,
                          timeout: float = 2.0) -> list[Rep]:
        """Ask every replier matching ``key_expr``; replies that fail to decode are skipped."""
        self._check("calls", service)
        out = []
        for reply in await self.query(key_expr, request, timeout=timeout):
            try:
                out.append(self._decode_reply(service, key_expr, reply))
            except RequestError as exc:
                self.log.warning("%s", exc)
        return out

    async def query(self, key_expr: str, request: Message | bytes, *, timeout: float) -> list[zenoh.Reply]:
        """Raw ``get``: all replies, gathered without blocking the loop."""
        payload = request if isinstance(request, bytes) else request.model_dump_json()
        return await self._gather_replies(
            lambda callback: self.session.get(key_expr, callback, payload=payload, encoding=_JSON, timeout=timeout),
            timeout)

    async def _gather_replies(self, start: Callable[[zenoh.handlers.Callback], None],
                              timeout: float) -> list[zenoh.Reply]:
        """Start a query with a callback handler and await its end (Zenoh drops the handler)."""
        done: asyncio.Future[None] = self._loop.create_future()
        replies: list[zenoh.Reply] = []

        def finished() -> None:
            self._loop.call_soon_threadsafe(lambda: done.done() or done.set_result(None))

        # run on Zenoh's thread (indirect=False): appending and waking the loop never block, and an
        # indirect callback starts a Python thread per query, a start the loop waited for (100 ms
        # and more on a loaded machine, seen by the test suite's former slow-callback check)
        start(zenoh.handlers.Callback(replies.append, finished, indirect=False))
        await asyncio.wait_for(done, timeout + 1.0)
        return replies

    def _decode_reply(self, service: Service[Req, Rep], key_expr: str, reply: zenoh.Reply) -> Rep:
        if reply.ok is None:
            raise RequestError(f"{key_expr} refused the request: {_refusal(reply)}")
        try:
            return service.reply.model_validate_json(reply.ok.payload.to_bytes())
        except ValidationError as exc:
            raise RequestError(f"{key_expr} sent a reply that does not decode: {_summarise(exc)}") from exc

    # ------------------------------------------------------------------ presence
    def watch_agents(self, handler: Callable[[str, bool], Awaitable[None]]) -> None:
        """Call ``handler(name, alive)`` when an agent's liveliness token appears or goes."""
        prefix = f"{self.namespace}/" + RuntimeKeys.LIVELINESS.format(agent="")
        bridge: Bridge[zenoh.Sample] = Bridge(self._loop, Delivery.LOSSLESS, 1024)

        async def deliver(sample: zenoh.Sample) -> None:
            await handler(str(sample.key_expr).removeprefix(prefix), sample.kind == zenoh.SampleKind.PUT)

        self._start(bridge, deliver)
        self._declared.append(self.session.liveliness().declare_subscriber(prefix + "*", bridge.push, history=True))

    async def live_agents(self, timeout: float = 2.0) -> list[str]:
        """Names of the agents whose liveliness tokens are present now."""
        prefix = f"{self.namespace}/" + RuntimeKeys.LIVELINESS.format(agent="")
        replies = await self._gather_replies(
            lambda callback: self.session.liveliness().get(prefix + "*", callback, timeout=timeout), timeout)
        return sorted(str(r.ok.key_expr).removeprefix(prefix) for r in replies if r.ok is not None)

    # ------------------------------------------------------------------ errors, lifecycle
    def report_error(self, key: str, error: str, payload: bytes = b"") -> ErrorReport:
        """Log a refused payload or failed handler and publish it on the error key."""
        self.log.warning("refused payload on %s: %s", key, error)
        report = ErrorReport(agent=self.agent, key=key, error=error, excerpt=_excerpt(payload))
        if not self._closed:
            self.publish(RuntimeKeys.ERRORS, report, agent=self.agent)
        return report

    def declare(self, entity: Any) -> Any:
        """Hand a raw Zenoh declaration (token, advanced subscriber, ...) to the bus to undeclare."""
        self._declared.append(entity)
        return entity

    def _start(self, bridge: Bridge, consume: Callable[[Any], Awaitable[None] | None],
               on_error: Callable[[Any, Exception], None] | None = None) -> None:
        self._bridges.append(bridge)
        self._pumps.append(self._loop.create_task(bridge.pump(consume, on_error), name=f"{self.agent}-pump"))

    async def close(self) -> None:
        """Undeclare everything this bus declared; safe to call twice and under cancellation."""
        if self._closed:
            return
        self._closed = True
        if self._writer is not None:  # what was published goes out before its publishers go
            await self._writer.close(_CLOSE_DRAIN_S)
        for bridge in self._bridges:
            bridge.close()
        for entity in reversed(self._declared):
            try:
                entity.undeclare()
            except Exception:  # the session may already be gone; keep undeclaring the rest
                self.log.debug("undeclare failed", exc_info=True)
        for publisher in self._publishers.values():
            try:
                publisher.undeclare()
            except Exception:
                self.log.debug("undeclare failed", exc_info=True)
        for task in self._pumps:
            task.cancel()
        await asyncio.gather(*self._pumps, return_exceptions=True)
        self._declared.clear()
        self._publishers.clear()


class PublishPolicy(Protocol):
    """What a publisher needs to know of its key: a ``Topic``, a catalog entry, a recorded channel."""

    @property
    def droppable(self) -> bool: ...
    @property
    def durable(self) -> bool: ...
    @property
    def depth(self) -> int: ...


def declare_topic_publisher(session: zenoh.Session, topic: PublishPolicy, key: str, *, lossless: bool = False):
    """The publisher a topic's policy asks for: congestion control DROP only for droppable topics
    (BLOCK for every topic when ``lossless``), an advanced publisher with a cache for durable ones."""
    droppable = topic.droppable and not lossless
    congestion = zenoh.CongestionControl.DROP if droppable else zenoh.CongestionControl.BLOCK
    if not topic.durable:
        return session.declare_publisher(key, encoding=_JSON, congestion_control=congestion)
    return zenoh.ext.declare_advanced_publisher(
        session, key, encoding=_JSON, congestion_control=congestion,
        cache=zenoh.ext.CacheConfig(max_samples=topic.depth),
        sample_miss_detection=zenoh.ext.MissDetectionConfig(heartbeat=_HEARTBEAT_S), publisher_detection=True)


def await_subscribers(session: zenoh.Session, key: str, deadline: float,
                      stop: Callable[[], bool] = lambda: False) -> bool:
    """Block until the network has told this session of a subscriber to ``key``, or until ``deadline``
    (``time.monotonic()``) or ``stop()``: a put before that reaches nobody. For tools, not for a loop."""
    probe = session.declare_publisher(key)
    try:
        while not probe.matching_status.matching:
            if time.monotonic() >= deadline or stop():
                return False
            time.sleep(_MATCH_POLL_S)
        return True
    finally:
        probe.undeclare()


def _placeholders(suffix: str) -> list[str]:
    return [name for _, name, _, _ in string.Formatter().parse(suffix) if name is not None]


def _publisher_key(topic: Topic, key_fields: dict[str, str]) -> object:
    """Which declared publisher a publication goes to: one per topic and filled-in key."""
    return (topic.suffix, *key_fields.values()) if key_fields else topic.suffix


def _callback(bridge: Bridge) -> zenoh.handlers.Callback:
    """Zenoh hands samples to the bridge on a Python thread of its own (``indirect=True``).

    Measured with benchmarks/bus.py: running ``push`` directly on Zenoh's network thread
    (``indirect=False``) halved throughput, the network thread then fighting the event loop
    for the GIL on every sample. A full lossless queue makes the callback thread wait, which
    is the back-pressure the LOSSLESS policy promises.
    """
    return zenoh.handlers.Callback(bridge.push, indirect=True)


def _refusal(reply: zenoh.Reply) -> str:
    """Why a replier refused: the ``error`` of its ErrorReport (the report's JSON, with the request
    escaped inside it, read as JSON in JSON), else the error payload as text."""
    payload = reply.err.payload.to_bytes() if reply.err is not None else b""
    try:
        return ErrorReport.model_validate_json(payload).error.removeprefix("refused: ")
    except ValidationError:
        return payload.decode("utf-8", errors="replace") or "no reason given"


def _summarise(exc: ValidationError) -> str:
    """A one-line reason, naming each bad field: what a remote sender needs to fix it."""
    parts = []
    for err in exc.errors()[:5]:
        loc = ".".join(str(p) for p in err["loc"]) or "<payload>"
        parts.append(f"{loc}: {err['msg']}")
    more = f" (+{exc.error_count() - 5} more)" if exc.error_count() > 5 else ""
    return f"invalid {exc.title}: " + "; ".join(parts) + more
