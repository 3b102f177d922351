"""A ROS 2 node, publisher and subscription on a plain Zenoh session, as rmw_zenoh makes them.

What a ROS 2 node on rmw_zenoh sees of these: a node in ``ros2 node list`` (its liveliness token),
its publishers and subscriptions in ``ros2 topic list`` / ``info`` (theirs), and samples on the
topic's key with CDR payloads and the 33-byte attachment. A subscription never raises into Zenoh's
thread for what the other side sends: a sample without the attachment, with a malformed one, or
whose payload is not CDR of the topic's type is handed to ``on_fault`` as a ``Fault`` and the
subscription keeps serving.

Callbacks run on a thread of zenoh-python's unless a ``loop`` is given, in which case samples
cross to that asyncio loop through a ``runtime.bridge.Bridge`` whose policy is the subscription's
QoS history: KEEP_LAST n keeps the newest n samples the loop has not taken yet (a camera faster
than its reader loses old frames, never the loop's time), KEEP_ALL makes Zenoh's thread wait.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, Self

import zenoh

from cil.runtime.bridge import Bridge
from cil.runtime.ros2.attachment import GID_SIZE, Attachment, AttachmentError, decode_attachment
from cil.runtime.ros2.interfaces import CdrError, Interfaces
from cil.runtime.ros2.names import (
    LIVELINESS_ROOT,
    Durability,
    History,
    NodeIdentity,
    Qos,
    Reliability,
    endpoint_token,
    node_token,
    topic_key,
)
from cil.runtime.schemas import Delivery

log = logging.getLogger(__name__)

#: What went wrong with a sample from the other side.
FaultKind = Literal["attachment", "payload", "handler"]


@dataclass(frozen=True)
class Received:
    """One decoded sample: the message (rosbags' dataclass), who sent it and when (the attachment)."""

    message: Any
    attachment: Attachment
    key: str


@dataclass(frozen=True)
class Fault:
    """A sample the subscription could not take: which key, what was wrong, and how big it was."""

    key: str
    kind: FaultKind
    detail: str
    payload_size: int


class Ros2Node:
    """A ROS 2 node of ``interfaces``' distribution on ``session``: its token lives until ``close``.

    The node does not own the session (an agent's bus does); it owns its token and every publisher
    and subscription it made, and undeclares them all in ``close``. Entity ids count up from the
    node's id, as rmw_zenoh numbers a context's entities, so each endpoint's token is distinct.
    """

    def __init__(self, session: zenoh.Session, interfaces: Interfaces, name: str, *, namespace: str = "/",
                 domain: int = 0, enclave: str = "", node_id: int = 0) -> None:
        self.session = session
        self.interfaces = interfaces
        self.identity = NodeIdentity(domain=domain, zid=str(session.info.zid()), node_id=node_id, name=name,
                                     namespace=namespace, enclave=enclave)
        self._entity_ids = itertools.count(node_id + 1)
        self._endpoints: list[Ros2Publisher | Ros2Subscription] = []
        self._token = session.liveliness().declare_token(node_token(self.identity))

    def key(self, topic: str, typename: str) -> str:
        """The key expression this node's endpoints of ``topic`` use (resolved in its namespace)."""
        return topic_key(self.identity.domain, topic, typename, self.interfaces.type_hash(typename),
                         self.identity.namespace)

    def _token_of(self, kind: Literal["MP", "MS"], topic: str, typename: str, qos: Qos) -> tuple[int, str]:
        entity_id = next(self._entity_ids)
        token = endpoint_token(self.identity, entity_id, kind, topic, typename,
                               self.interfaces.type_hash(typename), qos)
        return entity_id, token

    def publisher(self, topic: str, typename: str, qos: Qos | None = None) -> Ros2Publisher:
        """A publisher of ``typename`` on ``topic``; its token announces it (MP) until the node closes."""
        publisher = Ros2Publisher(self, topic, typename, qos or Qos())
        self._endpoints.append(publisher)
        return publisher

    def subscription(self, topic: str, typename: str, on_message: Callable[[Received], None],
                     on_fault: Callable[[Fault], None], qos: Qos | None = None,
                     loop: asyncio.AbstractEventLoop | None = None) -> Ros2Subscription:
        """A subscription to ``topic``: ``on_message`` for each decoded sample, ``on_fault`` for each
        sample it could not take (see ``Fault``); both on ``loop`` when given (the caller's running
        loop), through a bridge that keeps what ``qos`` keeps."""
        subscription = Ros2Subscription(self, topic, typename, on_message, on_fault, qos or Qos(), loop)
        self._endpoints.append(subscription)
        return subscription

    def close(self) -> None:
        """Undeclare every endpoint, then the node's token (the session stays open)."""
        while self._endpoints:
            self._endpoints.pop().close()
        self._token.undeclare()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Ros2Publisher:
    """Puts messages as CDR with rmw_zenoh's attachment (sequence from 1, send time, this GID).

    Reliable QoS blocks under congestion as rmw_zenoh's reliable publishers do; best effort drops.
    TRANSIENT_LOCAL (a cache late joiners query) is not implemented and is refused.
    """

    def __init__(self, node: Ros2Node, topic: str, typename: str, qos: Qos) -> None:
        if qos.durability == Durability.TRANSIENT_LOCAL:
            raise ValueError(f"publisher of {topic!r}: TRANSIENT_LOCAL durability is not supported (volatile only)")
        self.typename = typename
        self.key = node.key(topic, typename)
        self.entity_id, self.token_key = node._token_of("MP", topic, typename, qos)
        self.gid = os.urandom(GID_SIZE)
        self._interfaces = node.interfaces
        self._sequence = itertools.count(1)
        congestion = (zenoh.CongestionControl.BLOCK if qos.reliability == Reliability.RELIABLE
                      else zenoh.CongestionControl.DROP)
        self._publisher = node.session.declare_publisher(self.key, congestion_control=congestion)
        self._token = node.session.liveliness().declare_token(self.token_key)

    def publish(self, message: Any) -> Attachment:
        """Encode and put ``message``; returns the attachment it went with."""
        payload = self._interfaces.encode(message, self.typename)
        attachment = Attachment(next(self._sequence), time.time_ns(), self.gid)
        self._publisher.put(payload, attachment=attachment.encode())
        return attachment

    def close(self) -> None:
        self._token.undeclare()
        self._publisher.undeclare()


class Ros2Subscription:
    """Takes a topic's samples: attachment checked, payload decoded, faults reported (see module doc)."""

    def __init__(self, node: Ros2Node, topic: str, typename: str, on_message: Callable[[Received], None],
                 on_fault: Callable[[Fault], None], qos: Qos, loop: asyncio.AbstractEventLoop | None) -> None:
        self.typename = typename
        self.key = node.key(topic, typename)
        self.entity_id, self.token_key = node._token_of("MS", topic, typename, qos)
        self._interfaces = node.interfaces
        self._on_message = on_message
        self._on_fault = on_fault
        self._bridge: Bridge[Received | Fault] | None = None
        self._pump: asyncio.Task | None = None
        if loop is not None:
            delivery = Delivery.LOSSLESS if qos.history == History.KEEP_ALL else Delivery.LATEST
            self._bridge = Bridge(loop, delivery, max(qos.depth, 1))
            self._pump = loop.create_task(self._bridge.pump(self._deliver), name=f"ros2-{self.key}")
        self._subscriber = node.session.declare_subscriber(self.key, self._on_sample)
        self._token = node.session.liveliness().declare_token(self.token_key)

    def take(self, key: str, payload: bytes, attachment: bytes | None) -> Received | Fault:
        """What a sample with this payload and attachment is to this subscription (no I/O)."""
        try:
            header = decode_attachment(attachment)
        except AttachmentError as exc:
            return Fault(key, "attachment", str(exc), len(payload))
        try:
            message = self._interfaces.decode(payload, self.typename)
        except CdrError as exc:
            return Fault(key, "payload", str(exc), len(payload))
        return Received(message, header, key)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        # Zenoh's thread: decode here (cheap), never raise, hand the result on
        attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
        taken = self.take(str(sample.key_expr), sample.payload.to_bytes(), attachment)
        if self._bridge is not None:
            self._bridge.push(taken)
        else:
            self._deliver(taken)

    @property
    def dropped(self) -> int:
        """Samples the loop did not take in time and the QoS depth let go (0 without a loop)."""
        return self._bridge.dropped if self._bridge is not None else 0

    def _deliver(self, taken: Received | Fault) -> None:
        if isinstance(taken, Fault):
            self._report(taken)
            return
        try:
            self._on_message(taken)
        except Exception as exc:  # a handler's bug is reported like bad input, never kills the subscription
            log.exception("handler of %s failed", self.key)
            self._report(Fault(taken.key, "handler", f"{type(exc).__name__}: {exc}", 0))

    def _report(self, fault: Fault) -> None:
        try:
            self._on_fault(fault)
        except Exception:
            log.exception("fault handler of %s failed on %s", self.key, fault)

    def close(self) -> None:
        self._token.undeclare()
        self._subscriber.undeclare()
        if self._bridge is not None:
            self._bridge.close()  # the pump then returns


def graph_tokens(session: zenoh.Session, domain: int | None = None, timeout_s: float = 2.0) -> list[str]:
    """The live ROS 2 graph tokens on the network, sorted: what ``ros2 node list`` and ``ros2 topic
    list`` are built from (every token under ``@ros2_lv``, of ``domain`` or of all domains).

    ``names.parse_token`` reads one; tokens are listed as they are, another implementation's included.
    """
    pattern = f"{LIVELINESS_ROOT}/{domain}/**" if domain is not None else f"{LIVELINESS_ROOT}/**"
    replies = session.liveliness().get(pattern, timeout=timeout_s)
    return sorted(str(reply.ok.key_expr) for reply in replies if reply.ok is not None)
