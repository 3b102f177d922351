"""What an agent class does on the bus: the topics it publishes and subscribes to, the services it
serves and calls.

Each agent class declares these next to its ``Params`` (``publishes``, ``subscribes``, ``serves``,
``calls``: keys from ``runtime.schemas``). The bus refuses, when the code declares it, a
publication, subscription, queryable or request its class did not declare, so the declaration
cannot drift from the code; with ``[security]`` on, the router's access control is generated from
the same declarations (``runtime.access``), and `cil keys` shows who publishes and reads each key.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from cil.messages import Keys
from cil.runtime.schemas import RuntimeKeys, Service, Topic

Role = Literal["publishes", "subscribes", "serves", "calls"]
ROLES: tuple[Role, ...] = ("publishes", "subscribes", "serves", "calls")

#: What the runtime does for every agent whatever its class: reports refused payloads on its own
#: error key and answers `cil status` on its own info key.
RUNTIME_PUBLISHES = (RuntimeKeys.ERRORS,)
RUNTIME_SERVES = (RuntimeKeys.AGENT_INFO,)


class UndeclaredKeyError(PermissionError):
    """An agent's code used a key its class does not declare (a bug in that class)."""


def key_name(entry: Topic | Service) -> str:
    """``Keys.NAME`` for a registry entry, or its suffix for one defined elsewhere (tests)."""
    for name, value in Keys.topics() + Keys.services():
        if value is entry:
            return f"Keys.{name}"
    return entry.suffix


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
                    raise TypeError(f"{agent_cls.__qualname__}.{role} holds {entry!r}: use keys from runtime.schemas")
            return frozenset(entries)

        return cls(owner=f"{agent_cls.__module__}:{agent_cls.__qualname__}",
                   publishes=declared("publishes", RUNTIME_PUBLISHES), subscribes=declared("subscribes"),
                   serves=declared("serves", RUNTIME_SERVES), calls=declared("calls"))

    def check(self, role: Role, entry: Topic | Service, agent: str) -> None:
        """Raise ``UndeclaredKeyError`` unless ``entry`` is declared under ``role``."""
        if entry not in getattr(self, role):
            cls_name = self.owner.rpartition(":")[2]
            raise UndeclaredKeyError(
                f"agent {agent!r} ({self.owner}) {role.removesuffix('s')}s {entry.suffix!r}, which its class does "
                f"not declare: add {key_name(entry)} to {cls_name}.{role}")


def roles_by_key(classes: list[type]) -> dict[Any, dict[Role, list[str]]]:
    """Registry entry -> role -> names of the classes that declare it (for `cil keys`)."""
    out: dict[Any, dict[Role, list[str]]] = {}
    for agent_cls in classes:
        interface = Interface.of(agent_cls)
        for role in ROLES:
            for entry in getattr(interface, role):
                out.setdefault(entry, {}).setdefault(role, []).append(agent_cls.__name__)
    return out
