"""What a key and a message are, and the runtime's own keys and messages.

A key is ``<namespace>/<suffix>``; the namespace comes from config so that several robots can
share one Zenoh network. Each ``Topic`` ties a key to its message type and to the queue policy
its subscribers use; each ``Service`` ties a queryable key to its request and reply types.
Every message carries its schema ``version`` (a model changed incompatibly declares the next
one): a receiver refuses a version it does not know instead of misreading it.

Keys and messages of an application live in its own packages (as ROS keeps ``*_msgs``
packages) and are declared by its agent classes; the catalog of a system is built from those
declarations (``cil.runtime.catalog``). The runtime itself owns only what every agent does
whatever its class: report refused payloads, say who it is, show that it is alive; and the
launcher's own: whether the run is on.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import Enum
from functools import lru_cache
from typing import Annotated, Any, ClassVar, Generic, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, StringConstraints

SCHEMA_VERSION = 1

#: A key namespace: one robot (or system) on a shared Zenoh network, e.g. ``nao1`` or ``site-a/nao2``.
NAMESPACE_PATTERN = r"^[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*$"
Namespace = Annotated[str, StringConstraints(pattern=NAMESPACE_PATTERN, max_length=128)]


class Message(BaseModel):
    """Base of every message on the bus: JSON, unknown fields refused, NaN/inf refused, versioned."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    version: Literal[1] = SCHEMA_VERSION

    @classmethod
    def schema_version(cls) -> int:
        """The version this model's messages carry (its ``version`` field's default)."""
        return cls.model_fields["version"].default


M = TypeVar("M", bound=Message)
Req = TypeVar("Req", bound=Message)
Rep = TypeVar("Rep", bound=Message)


class Delivery(str, Enum):
    """What a subscriber's queue does when its handler falls behind.

    LATEST keeps only the newest ``depth`` samples (drops the oldest): right for state streams
    such as joint states, where a stale sample is worthless. LOSSLESS never drops: when the
    queue is full the Zenoh delivery thread waits, which pushes back on the publisher (its
    congestion control is BLOCK for these topics). Right for events such as demonstrations.
    """

    LATEST = "latest"
    LOSSLESS = "lossless"


@dataclass(frozen=True)
class Topic(Generic[M]):
    """A published key: ``suffix`` may hold ``{placeholders}`` filled per agent or id."""

    suffix: str
    message: type[M]
    delivery: Delivery
    depth: int
    doc: str
    #: The publisher may drop samples when the network is congested (CongestionControl.DROP).
    #: Only for streams nobody needs whole; the rest block instead, whatever their subscribers'
    #: queue policy (joint states are watched latest-only, but perception needs every one).
    droppable: bool = False
    #: The publisher keeps its last ``depth`` samples and subscribers ask for them when they (re)join
    #: or detect a gap (zenoh.ext advanced publisher/subscriber): what was published while a
    #: subscriber was down is recovered. Consumers must tolerate seeing a sample twice.
    durable: bool = False

    def key(self, namespace: str, **fields: str) -> str:
        return f"{namespace}/{self.suffix.format(**fields)}"

    def pattern(self, namespace: str) -> str:
        """The key with every placeholder replaced by ``*`` (subscribe to all of them)."""
        return f"{namespace}/{re.sub(r'{[^}]+}', '*', self.suffix)}"


@dataclass(frozen=True)
class Service(Generic[Req, Rep]):
    """A queryable key: a ``get`` carries a ``request`` payload and receives a ``reply``."""

    suffix: str
    request: type[Req]
    reply: type[Rep]
    doc: str

    def key(self, namespace: str, **fields: str) -> str:
        return f"{namespace}/{self.suffix.format(**fields)}"


# --------------------------------------------------------------------------- declarations on the wire

class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MessageSchema(_Spec):
    """A message model as a client in any language knows it: its name, version and JSON Schema."""

    name: str = Field(description="module.Class of the model, e.g. cil.messages.body.JointState")
    version: int = Field(description="the version its messages carry (Message.schema_version)")
    json_schema: dict[str, Any] = Field(description="the model's JSON Schema (pydantic's, validation mode)")

    @staticmethod
    @lru_cache(maxsize=None)
    def of(model: type[Message]) -> "MessageSchema":
        return MessageSchema(name=f"{model.__module__}.{model.__qualname__}", version=model.schema_version(),
                             json_schema=model.model_json_schema())


class TopicSpec(_Spec):
    """What a ``Topic`` declares, without Python: its suffix, message and policy."""

    suffix: str
    message: str = Field(description="MessageSchema.name of its message")
    delivery: Delivery
    depth: int
    durable: bool = False
    droppable: bool = False
    doc: str = ""

    @staticmethod
    def of(topic: "Topic") -> "TopicSpec":
        return TopicSpec(suffix=topic.suffix, message=MessageSchema.of(topic.message).name, delivery=topic.delivery,
                         depth=topic.depth, durable=topic.durable, droppable=topic.droppable, doc=topic.doc)


class ServiceSpec(_Spec):
    """What a ``Service`` declares, without Python: its suffix, request and reply."""

    suffix: str
    request: str = Field(description="MessageSchema.name of its request")
    reply: str = Field(description="MessageSchema.name of its reply")
    doc: str = ""

    @staticmethod
    def of(service: "Service") -> "ServiceSpec":
        return ServiceSpec(suffix=service.suffix, request=MessageSchema.of(service.request).name,
                           reply=MessageSchema.of(service.reply).name, doc=service.doc)


class Declarations(_Spec):
    """An agent class's declared keys (the runtime's own included) and each of their messages' schema
    once: what its ``AgentInfo`` announces, so that the live graph is the system's catalog."""

    publishes: tuple[TopicSpec, ...] = ()
    subscribes: tuple[TopicSpec, ...] = ()
    serves: tuple[ServiceSpec, ...] = ()
    calls: tuple[ServiceSpec, ...] = ()
    schemas: tuple[MessageSchema, ...] = ()

    @staticmethod
    def of(publishes: tuple["Topic", ...] = (), subscribes: tuple["Topic", ...] = (),
           serves: tuple["Service", ...] = (), calls: tuple["Service", ...] = ()) -> "Declarations":
        models: dict[str, type[Message]] = {}
        for topic in (*publishes, *subscribes):
            models[MessageSchema.of(topic.message).name] = topic.message
        for service in (*serves, *calls):
            for model in (service.request, service.reply):
                models[MessageSchema.of(model).name] = model

        def by_suffix(entries):
            return sorted(entries, key=lambda e: e.suffix)

        return Declarations(publishes=tuple(TopicSpec.of(t) for t in by_suffix(publishes)),
                            subscribes=tuple(TopicSpec.of(t) for t in by_suffix(subscribes)),
                            serves=tuple(ServiceSpec.of(s) for s in by_suffix(serves)),
                            calls=tuple(ServiceSpec.of(s) for s in by_suffix(calls)),
                            schemas=tuple(MessageSchema.of(models[n]) for n in sorted(models)))


# --------------------------------------------------------------------------- the runtime's own

class ErrorReport(Message):
    """Why a payload was refused or a handler failed; the agent goes on serving."""

    agent: str
    key: str = Field(description="key expression the bad payload arrived on")
    error: str
    excerpt: str = Field(default="", description="start of the offending payload, for debugging")


class LoopLag(BaseModel):
    """How late the agent's event loop ran a callback due at a known time, since the agent was up
    (``runtime.lag``): what any message, query or answer due then waited too."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    samples: int = 0
    p50_ms: float = 0.0
    p99_ms: float = 0.0
    max_ms: float = 0.0
    period_ms: float = Field(default=0.0, description="how often the probe asks to run")


class AgentInfo(Message):
    """What `cil status` shows for one live agent, and what its class declares (`cil keys --connect`,
    the recorder's schemas). Version 2: version 1 had no ``declares``."""

    version: Literal[2] = 2
    name: str
    cls: str = Field(description="import path package.module:Class")
    pid: int
    host: str
    started_at: float = Field(description="UNIX time the agent started")
    uptime_s: float
    declares: Declarations = Field(default_factory=Declarations,
                                   description="the keys its class declares, with their messages' JSON Schemas")
    loop_lag: LoopLag = Field(default_factory=LoopLag, description="its event loop's lag so far")


class Empty(Message):
    """A request or reply with no content."""


class RunState(Message):
    """Where a launched run is: what an agent attached to it, or a recorder, stops on."""

    phase: Literal["running", "finished"]
    run: str = Field(description="the run's id (its run folder's name): an agent stops with the run it joined")
    reason: str = Field(default="", description="how the run finished: completed, stopped by SIGINT, "
                        "agent <name> failed, ...")


class RuntimeKeys:
    """The keys every agent has whatever its class (the runtime declares them for it), and the
    launcher's run state, which any agent may follow."""

    ERRORS: ClassVar = Topic("errors/{agent}", ErrorReport, Delivery.LOSSLESS, 1024,
                             "refused payloads and failed handlers, per agent")
    AGENT_INFO: ClassVar = Service("agents/{agent}", Empty, AgentInfo, "who an agent is and what it declares")
    RUN_STATE: ClassVar = Topic("run/state", RunState, Delivery.LATEST, 1,
                                "the launcher's run: running when it starts, finished (and how) when it ends; "
                                "attached agents stop with it", durable=True)
    #: liveliness token of each agent (a liveliness key, not a data key)
    LIVELINESS: ClassVar[str] = "agents/{agent}"
