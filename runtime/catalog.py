"""The catalog of a system: every key its agents use, built from what their classes declare.

There is no global list of keys. A system's keys are the union of what its agent classes declare
(``publishes``, ``subscribes``, ``serves``, ``calls``) and the runtime's own (``RuntimeKeys``),
each entry with its message's schema name, version and JSON Schema (request and reply for a
service), its queue policy, its doc, and which classes (or, live, which agents) play which role.
A user's key and schema are entries like the project's own.

Built statically from classes (``Catalog.of_classes``: docs/wire.md, `cil keys CONFIG`, the
recorder of a launched run) or live from the ``AgentInfo`` every agent serves (``Catalog.of_infos``;
``runtime.graph`` asks a running system), both through the same ``Declarations``. A concrete key
is matched to its entry by the entry's suffix pattern, a ``{placeholder}`` standing for one chunk.
Pure: no Zenoh.
"""

from __future__ import annotations

import re
import string
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from cil.runtime.interface import ROLES, Interface, Role
from cil.runtime.schemas import (AgentInfo, Declarations, Delivery, MessageSchema, RuntimeKeys, Service, ServiceSpec,
                                 Topic, TopicSpec)

Kind = Literal["topic", "service"]


class CatalogError(ValueError):
    """Two declarations of one key (or two models of one name) disagree; the message names who."""


def placeholders(suffix: str) -> list[str]:
    """``errors/{agent}`` -> ``["agent"]``."""
    return [name for _, name, _, _ in string.Formatter().parse(suffix) if name]


def relative_key(key: str, namespace: str) -> str:
    """``<ns>/a/b`` -> ``a/b``; a key outside the namespace stays whole."""
    prefix = f"{namespace}/"
    return key[len(prefix):] if key.startswith(prefix) else key


def _regex(suffix: str) -> re.Pattern[str]:
    parts = re.split(r"({[^}]+})", suffix)
    return re.compile("^" + "".join("[^/]+" if p.startswith("{") else re.escape(p) for p in parts) + "$")


@dataclass(frozen=True)
class Entry:
    """One key of the system: a topic (``schemas`` = its message) or a service (request, reply)."""

    kind: Kind
    suffix: str
    doc: str
    schemas: tuple[MessageSchema, ...]
    delivery: Delivery | None = None
    depth: int = 0
    durable: bool = False
    droppable: bool = False
    #: role -> who plays it: class names (static) or agent names (live)
    players: Mapping[Role, tuple[str, ...]] = field(default_factory=dict, compare=False)

    @property
    def message(self) -> MessageSchema:
        """A topic's message (a service's request)."""
        return self.schemas[0]

    @property
    def request(self) -> MessageSchema:
        return self.schemas[0]

    @property
    def reply(self) -> MessageSchema:
        return self.schemas[-1]

    @property
    def runtime(self) -> bool:
        """One of the keys the runtime itself declares for every agent."""
        return self.suffix in _RUNTIME_SUFFIXES

    def key(self, namespace: str, **fields: str) -> str:
        """The key in ``namespace``; a placeholder not given becomes ``*``."""
        return f"{namespace}/" + self.suffix.format(**{**{n: "*" for n in placeholders(self.suffix)}, **fields})

    def matches(self, relative: str) -> bool:
        return _regex(self.suffix).match(relative) is not None

    def to_json(self) -> dict[str, Any]:
        """The entry as `cil keys --json` prints it (JSON Schemas whole)."""
        out: dict[str, Any] = {"kind": self.kind, "suffix": self.suffix, "doc": self.doc}
        names = ("message",) if self.kind == "topic" else ("request", "reply")
        for name, schema in zip(names, self.schemas):
            out[name] = schema.model_dump()
        if self.kind == "topic":
            out.update(delivery=self.delivery.value, depth=self.depth, durable=self.durable, droppable=self.droppable)
        out["players"] = {role: list(who) for role, who in self.players.items()}
        return out


_Spec = TopicSpec | ServiceSpec


def _runtime_declarations() -> Declarations:
    own = [v for v in vars(RuntimeKeys).values() if isinstance(v, Topic | Service)]
    return Declarations.of(publishes=tuple(v for v in own if isinstance(v, Topic)),
                           serves=tuple(v for v in own if isinstance(v, Service)))


_RUNTIME = _runtime_declarations()
_RUNTIME_SUFFIXES = frozenset(s.suffix for s in (*_RUNTIME.publishes, *_RUNTIME.serves))


class Catalog:
    """The keys of one system. Starts with the runtime's own; ``add`` grows it by one agent's declarations."""

    def __init__(self) -> None:
        self._specs: dict[tuple[Kind, str], _Spec] = {}
        self._players: dict[tuple[Kind, str], dict[Role, list[str]]] = {}
        self._schemas: dict[str, MessageSchema] = {}
        #: declarations refused by ``of_infos`` (they disagreed with an earlier agent's), one line each
        self.problems: list[str] = []
        self.add(_RUNTIME, who=None)

    # ---- building
    @classmethod
    def of_classes(cls, classes: Iterable[type]) -> "Catalog":
        """What these agent classes declare; ``CatalogError`` when two disagree about a key or model."""
        catalog = cls()
        for agent_cls in classes:
            catalog.add(Interface.of(agent_cls).declarations, who=agent_cls.__name__)
        return catalog

    @classmethod
    def of_infos(cls, infos: Iterable[AgentInfo]) -> "Catalog":
        """What live agents announce; an agent whose declarations disagree with an earlier one's is
        left out and named in ``problems`` (a tool still shows the rest)."""
        catalog = cls()
        for info in sorted(infos, key=lambda i: i.name):
            catalog.add_info(info)
        return catalog

    def add_info(self, info: AgentInfo) -> bool:
        """Add one live agent's declarations (False, and a line in ``problems``, when they disagree)."""
        try:
            self.add(info.declares, who=info.name)
        except CatalogError as exc:
            self.problems.append(f"agent {info.name} ({info.cls}): {exc}")
            return False
        return True

    def add(self, declarations: Declarations, who: str | None) -> None:
        """Add what ``who`` declares; all of it or, on a disagreement, nothing (``CatalogError``)."""
        conflicts = []
        for schema in declarations.schemas:
            known = self._schemas.get(schema.name)
            if known is not None and known != schema:
                conflicts.append(f"message {schema.name}: {who}'s model (version {schema.version}) is not the one "
                                 f"{self._who_uses(schema.name)} use (version {known.version}); a changed model "
                                 "must declare the next version, and every agent of a system use the same")
        for role in ROLES:
            for spec in getattr(declarations, role):
                known = self._specs.get(_id(spec))
                if known is not None and known != spec:
                    conflicts.append(f"{spec.suffix}: {who} declares {_describe(spec)}, but "
                                     f"{self._who(_id(spec))} declare {_describe(known)}")
        if conflicts:
            raise CatalogError("; ".join(conflicts))
        self._schemas.update({s.name: s for s in declarations.schemas})
        for role in ROLES:
            for spec in getattr(declarations, role):
                self._specs[_id(spec)] = spec
                players = self._players.setdefault(_id(spec), {})
                if who is not None and who not in players.get(role, ()):
                    players.setdefault(role, []).append(who)

    def _who(self, ident: tuple[Kind, str]) -> str:
        names = sorted({n for names in self._players.get(ident, {}).values() for n in names})
        return ", ".join(names) or "the runtime"

    def _who_uses(self, name: str) -> str:
        users = [ident for ident, spec in self._specs.items() if name in _messages(spec)]
        return ", ".join(sorted({self._who(i) for i in users})) or "others"

    # ---- reading
    def entries(self, kind: Kind | None = None) -> list[Entry]:
        """Every entry (of one kind), by suffix."""
        return [self._entry(ident) for ident in sorted(self._specs, key=lambda i: (i[1], i[0]))
                if kind is None or ident[0] == kind]

    def topics(self) -> list[Entry]:
        return self.entries("topic")

    def services(self) -> list[Entry]:
        return self.entries("service")

    def schema(self, name: str) -> MessageSchema:
        return self._schemas[name]

    def find(self, relative: str, kind: Kind = "topic") -> Entry | None:
        """The entry of a concrete key (relative to the namespace), or None when no one declares it.
        When several patterns match, the one with the fewest placeholders wins (``a/b`` over ``a/{x}``)."""
        matching = [ident for ident in self._specs if ident[0] == kind and _regex(ident[1]).match(relative)]
        if not matching:
            return None
        return self._entry(min(matching, key=lambda i: (len(placeholders(i[1])), -len(i[1]))))

    def durable_topics(self) -> list[Entry]:
        return [entry for entry in self.topics() if entry.durable]

    def to_json(self) -> list[dict[str, Any]]:
        return [entry.to_json() for entry in self.entries()]

    def _entry(self, ident: tuple[Kind, str]) -> Entry:
        spec = self._specs[ident]
        players = {role: tuple(names) for role, names in self._players.get(ident, {}).items()}
        schemas = tuple(self._schemas[name] for name in _messages(spec))
        if isinstance(spec, TopicSpec):
            return Entry("topic", spec.suffix, spec.doc, schemas, spec.delivery, spec.depth, spec.durable,
                         spec.droppable, players)
        return Entry("service", spec.suffix, spec.doc, schemas, players=players)


def _id(spec: _Spec) -> tuple[Kind, str]:
    return ("topic" if isinstance(spec, TopicSpec) else "service", spec.suffix)


def _messages(spec: _Spec) -> tuple[str, ...]:
    return (spec.message,) if isinstance(spec, TopicSpec) else (spec.request, spec.reply)


def _describe(spec: _Spec) -> str:
    if isinstance(spec, TopicSpec):
        return (f"{spec.message} ({spec.delivery.value} {spec.depth}{', durable' if spec.durable else ''}"
                f"{', droppable' if spec.droppable else ''}, {spec.doc!r})")
    return f"{spec.request} -> {spec.reply} ({spec.doc!r})"
