"""What an agent class does on the bus: the topics it publishes and subscribes to, the services it
serves and calls.

Each agent class declares these next to its ``Params`` (``publishes``, ``subscribes``, ``serves``,
``calls``: ``Topic`` and ``Service`` objects, defined wherever the application or its user keeps
them). The bus refuses, when the code declares it, a publication, subscription, queryable or
request its class did not declare, so the declaration cannot drift from the code. Everything else
is built from the same declarations: the system's catalog (``runtime.catalog``: `cil keys`, the
recorder's schemas, docs/wire.md), the agent's info (so a live system announces them) and, with
``[security]`` on, the router's access control (``runtime.access``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Literal

from cil.runtime.schemas import Declarations, RuntimeKeys, Service, Topic

Role = Literal["publishes", "subscribes", "serves", "calls"]
ROLES: tuple[Role, ...] = ("publishes", "subscribes", "serves", "calls")

#: What the runtime does for every agent whatever its class: reports refused payloads on its own
#: error key, answers `cil status` on its own info key, and, for an attached agent, follows the
#: run's state to stop when the run finishes.
RUNTIME_PUBLISHES = (RuntimeKeys.ERRORS,)
RUNTIME_SUBSCRIBES = (RuntimeKeys.RUN_STATE,)
RUNTIME_SERVES = (RuntimeKeys.AGENT_INFO,)


class UndeclaredKeyError(PermissionError):
    """An agent's code used a key its class does not declare (a bug in that class)."""


@dataclass(frozen=True)
class Interface:
    """The declared bus interface of one agent class (runtime's own keys included)."""

    owner: str
    publishes: frozenset[Topic]
    subscribes: frozenset[Topic]
    serves: frozenset[Service]
    calls: frozenset[Service]

    @classmethod
    def of(cls, agent_cls: type) -> "Interface":
        def declared(role: Role, extra: tuple = ()) -> frozenset:
            entries = tuple(getattr(agent_cls, role, ())) + extra
            for entry in entries:
                if not isinstance(entry, Topic if role in ("publishes", "subscribes") else Service):
                    raise TypeError(f"{agent_cls.__qualname__}.{role} holds {entry!r}: use Topic and Service "
                                    "(cil.runtime.schemas)")
            return frozenset(entries)

        return cls(owner=f"{agent_cls.__module__}:{agent_cls.__qualname__}",
                   publishes=declared("publishes", RUNTIME_PUBLISHES),
                   subscribes=declared("subscribes", RUNTIME_SUBSCRIBES),
                   serves=declared("serves", RUNTIME_SERVES), calls=declared("calls"))

    @cached_property
    def declarations(self) -> Declarations:
        """The same, without Python: what the agent's info announces and the catalog is built from."""
        return Declarations.of(tuple(self.publishes), tuple(self.subscribes), tuple(self.serves), tuple(self.calls))

    def check(self, role: Role, entry: Topic | Service, agent: str) -> None:
        """Raise ``UndeclaredKeyError`` unless ``entry`` is declared under ``role``."""
        if entry not in getattr(self, role):
            cls_name = self.owner.rpartition(":")[2]
            kind = "topic" if isinstance(entry, Topic) else "service"
            raise UndeclaredKeyError(
                f"agent {agent!r} ({self.owner}) {role.removesuffix('s')}s {entry.suffix!r}, which its class does "
                f"not declare: add that {kind} to {cls_name}.{role}")
