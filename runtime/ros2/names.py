"""The names rmw_zenoh gives things on Zenoh: topic key expressions, liveliness tokens, QoS strings.

A ROS 2 node on rmw_zenoh (``docs/design.md`` of ros2/rmw_zenoh) publishes a topic's samples on
``<domain>/<topic>/<DDS type>/<type hash>`` and announces itself and each of its publishers and
subscriptions by liveliness tokens under ``@ros2_lv``: ``ros2 node list`` and ``ros2 topic list``
are made of those tokens. Pure string functions, so that the key forms are checked without a
session; nothing here knows which robot or which messages are on the other side.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

#: The liveliness tokens' root (every ROS 2 graph entity's token starts with it).
LIVELINESS_ROOT = "@ros2_lv"
#: What Humble's rmw_zenoh writes in the type-hash slot (it computes no type hashes).
NO_TYPE_HASH = "TypeHashNotSupported"
#: How an empty field (the default enclave, the root namespace) is written inside a token.
EMPTY_FIELD = "%"
#: The kinds of an endpoint's token: publisher, subscription, service server, service client.
EndpointKind = Literal["MP", "MS", "SS", "SC"]
NODE_KIND = "NN"

_TOKEN = r"[A-Za-z_][A-Za-z0-9_]*"
#: a ROS 2 name: tokens separated by single '/', absolute (leading '/') or relative
_NAME = re.compile(rf"^/?{_TOKEN}(/{_TOKEN})*$")
_NAMESPACE = re.compile(rf"^(/|(/{_TOKEN})+)$")
_NODE = re.compile(rf"^{_TOKEN}$")
_TYPE = re.compile(rf"^({_TOKEN})/(msg|srv|action)/([A-Z][A-Za-z0-9]*)$")
_HASH = re.compile(r"^(RIHS01_[0-9a-f]{64}|" + NO_TYPE_HASH + r")$")


def normalized_namespace(namespace: str) -> str:
    """``""`` or ``"/"`` -> ``"/"``; ``"nao"`` or ``"/nao/"`` -> ``"/nao"``: the form ROS 2 resolves names in.

    A namespace given in a config may or may not carry its slashes; the keys must not depend on that.
    """
    ns = "/" + namespace.strip("/")
    if not _NAMESPACE.match(ns):
        raise ValueError(f"namespace {namespace!r} is not a ROS 2 namespace (tokens of [A-Za-z0-9_] joined by '/')")
    return ns


def fully_qualified(name: str, namespace: str = "/") -> str:
    """The absolute name of topic ``name`` for a node in ``namespace``, as ROS 2 resolves it.

    An absolute name (leading ``/``) ignores the namespace; a relative one is put under it, so
    ``fully_qualified("joint_states", "/nao")`` is ``/nao/joint_states``. Private names (``~``)
    and substitutions (``{node}``) are refused rather than guessed.
    """
    if not _NAME.match(name):
        raise ValueError(f"topic {name!r} is not a ROS 2 name (tokens of [A-Za-z0-9_] joined by '/'; "
                         "'~' and substitutions are not supported)")
    if name.startswith("/"):
        return name
    ns = normalized_namespace(namespace)
    return f"{ns.rstrip('/')}/{name}"


def dds_type_name(typename: str) -> str:
    """``sensor_msgs/msg/JointState`` -> ``sensor_msgs::msg::dds_::JointState_``: the type as it
    appears in keys and tokens (the DDS mangling every rmw keeps for compatibility)."""
    match = _TYPE.match(typename)
    if match is None:
        raise ValueError(f"type {typename!r} is not of the form <package>/msg/<Name>")
    package, kind, name = match.groups()
    return f"{package}::{kind}::dds_::{name}_"


def _checked_hash(type_hash: str) -> str:
    if not _HASH.match(type_hash):
        raise ValueError(f"type hash {type_hash!r} is neither RIHS01_<64 hex> nor {NO_TYPE_HASH!r}")
    return type_hash


def _checked_domain(domain: int) -> int:
    # ROS 2 domain ids are 0..232 (the DDS port formula's range; rmw_zenoh keeps it)
    if not 0 <= domain <= 232:
        raise ValueError(f"domain id {domain} is outside 0..232")
    return domain


def topic_key(domain: int, topic: str, typename: str, type_hash: str, namespace: str = "/") -> str:
    """The key expression rmw_zenoh puts a topic's samples on.

    ``topic_key(0, "/joint_states", "sensor_msgs/msg/JointState", "RIHS01_a13e...")`` is
    ``0/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13e...``. The hash is part of
    the key, so publishers and subscribers of different type versions (or Humble, which writes
    ``TypeHashNotSupported``, and later distributions) do not meet.
    """
    name = fully_qualified(topic, namespace).strip("/")
    return f"{_checked_domain(domain)}/{name}/{dds_type_name(typename)}/{_checked_hash(type_hash)}"


def mangled(field: str) -> str:
    """A name as one field of a liveliness token: each ``/`` written ``%``, an empty field ``%``.

    A token is itself a key expression, so a namespace or topic must not add chunks to it.
    """
    return field.replace("/", "%") if field else EMPTY_FIELD


def unmangled(field: str) -> str:
    """The inverse of ``mangled`` for a namespace or topic field (a namespace ``%`` is the root ``/``;
    an enclave ``%`` is empty, which ``parse_token`` handles)."""
    return field.replace("%", "/")


class Reliability(IntEnum):
    """rmw's reliability policy values, as the QoS string writes them."""

    RELIABLE = 1
    BEST_EFFORT = 2


class Durability(IntEnum):
    """rmw's durability policy values, as the QoS string writes them."""

    TRANSIENT_LOCAL = 1
    VOLATILE = 2


class History(IntEnum):
    """rmw's history policy values, as the QoS string writes them."""

    KEEP_LAST = 1
    KEEP_ALL = 2


class Qos(BaseModel):
    """An endpoint's QoS as rmw_zenoh announces it in the endpoint's token.

    Only reliability, durability, history and depth are modelled: deadline, lifespan and liveliness
    stay at ROS 2's defaults (their fields are written empty), which is what naoqi_driver2's topics
    use. The defaults are ROS 2's default profile (reliable, volatile, keep last 10).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    reliability: Reliability = Reliability.RELIABLE
    durability: Durability = Durability.VOLATILE
    history: History = History.KEEP_LAST
    depth: int = Field(default=10, ge=0, le=2**31 - 1, description="samples kept for KEEP_LAST (0 with KEEP_ALL)")

    def token_field(self) -> str:
        """``rel:dur:hist,depth:dl_s,dl_ns:life_s,life_ns:liv,lease_s,lease_ns``, a policy left empty
        where it is rmw_zenoh's default: the default profile is ``::,10:,:,:,,``."""
        rel = "" if self.reliability == Reliability.RELIABLE else str(int(self.reliability))
        dur = "" if self.durability == Durability.VOLATILE else str(int(self.durability))
        hist = "" if self.history == History.KEEP_LAST else str(int(self.history))
        return f"{rel}:{dur}:{hist},{self.depth}:,:,:,,"


@dataclass(frozen=True)
class NodeIdentity:
    """Who a node is on the graph: what every one of its tokens starts with.

    ``zid`` is the Zenoh session's id (``str(session.info.zid())``); ``node_id`` numbers the node
    within its session (rmw_zenoh counts nodes and endpoints of a context from 0).
    """

    domain: int
    zid: str
    node_id: int
    name: str
    namespace: str = "/"
    enclave: str = ""

    def __post_init__(self) -> None:
        _checked_domain(self.domain)
        if not _NODE.match(self.name):
            raise ValueError(f"node name {self.name!r} is not a ROS 2 node name ([A-Za-z_][A-Za-z0-9_]*)")
        if not re.fullmatch(r"[0-9a-f]+", self.zid):
            raise ValueError(f"zid {self.zid!r} is not a Zenoh id (lowercase hex)")
        object.__setattr__(self, "namespace", normalized_namespace(self.namespace))

    def _prefix(self, entity_id: int, kind: str) -> str:
        return (f"{LIVELINESS_ROOT}/{self.domain}/{self.zid}/{self.node_id}/{entity_id}/{kind}/"
                f"{mangled(self.enclave)}/{mangled(self.namespace)}/{self.name}")


def node_token(node: NodeIdentity) -> str:
    """The node's liveliness token: ``@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<node>``.

    ``ros2 node list`` lists a node while this token is alive.
    """
    return node._prefix(node.node_id, NODE_KIND)


def endpoint_token(node: NodeIdentity, entity_id: int, kind: EndpointKind, topic: str, typename: str,
                   type_hash: str, qos: Qos) -> str:
    """An endpoint's liveliness token:
    ``@ros2_lv/<domain>/<zid>/<nid>/<eid>/<kind>/<enclave>/<namespace>/<node>/<topic>/<type>/<hash>/<qos>``.

    ``topic`` is resolved in the node's namespace; ``kind`` is MP (publisher), MS (subscription),
    SS (service server) or SC (service client). ``ros2 topic list`` and ``ros2 topic info`` read these.
    """
    name = fully_qualified(topic, node.namespace)
    return (f"{node._prefix(entity_id, kind)}/{mangled(name)}/{dds_type_name(typename)}/"
            f"{_checked_hash(type_hash)}/{qos.token_field()}")


@dataclass(frozen=True)
class GraphEntity:
    """One liveliness token read back: what ``ros2 node list`` / ``ros2 topic list`` would show of it."""

    domain: int
    zid: str
    node_id: int
    entity_id: int
    kind: str
    enclave: str
    namespace: str
    node: str
    topic: str | None = None
    dds_type: str | None = None
    type_hash: str | None = None
    qos: str | None = None


def parse_token(key: str) -> GraphEntity:
    """A liveliness token's fields (the inverse of ``node_token`` and ``endpoint_token``).

    Raises ValueError for a key that is not a node or endpoint token, naming what is wrong.
    """
    parts = key.split("/")
    if parts[0] != LIVELINESS_ROOT:
        raise ValueError(f"{key!r} is not under {LIVELINESS_ROOT}")
    if len(parts) == 9 and parts[5] == NODE_KIND:
        extra: list[str | None] = [None] * 4
    elif len(parts) == 13 and parts[5] in ("MP", "MS", "SS", "SC"):
        extra = [unmangled(parts[9]), parts[10], parts[11], parts[12]]
    else:
        raise ValueError(f"{key!r} is neither a node token (8 fields after {LIVELINESS_ROOT}, kind NN) "
                         "nor an endpoint token (12 fields, kind MP/MS/SS/SC)")
    enclave = "" if parts[6] == EMPTY_FIELD else unmangled(parts[6])
    namespace = unmangled(parts[7])
    return GraphEntity(int(parts[1]), parts[2], int(parts[3]), int(parts[4]), parts[5], enclave, namespace,
                       parts[8], *extra)
