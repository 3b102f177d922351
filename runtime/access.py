"""The router's access control, generated from what each agent class declares (deny by default).

Every message an agent sends or receives crosses the launcher's router (security mode puts every
agent in client mode), and the router checks it against these rules, per identity (the
user/password name), per message kind and per direction: *ingress* is what an identity sends
to the router, *egress* what the router hands it. Nothing is allowed unless a rule says so,
and a rule only ever names keys inside the system's namespace. What an identity gets:

- the topics its class publishes: ingress ``put`` (and ``delete`` never);
- the topics it subscribes to: ingress ``declare_subscriber``, egress ``put``;
- the services it serves: ingress ``declare_queryable`` and ``reply``, egress ``query``;
- the services it calls: ingress ``query``, egress ``reply``;
- liveliness: its own token ``<ns>/agents/<name>``; it may watch and list everyone's;
- the run's state ``<ns>/run/state``, which the launcher's router publishes itself: every identity
  may follow it (an attached agent stops with the run), as a subscriber of every class does;
- a durable topic (zenoh.ext advanced pub/sub) adds its ``<key>/@adv/...`` side channel: the
  publisher's cache answers late subscribers (``reply`` on the key itself), its presence token
  and heartbeats; the subscriber's history queries and its own token.

An identity in the credentials file with neither an agent nor an ``attach`` entry gets no rule:
it can open a session and do nothing else. Pure: config in, JSON-able dict out.
"""

from __future__ import annotations

import string
from dataclasses import dataclass, field
from typing import Any

from cil.runtime.interface import Interface
from cil.runtime.schemas import RuntimeKeys, Service, Topic

INGRESS, EGRESS = "ingress", "egress"


@dataclass(frozen=True)
class Grant:
    """One identity may use one agent name with one class's interface."""

    user: str
    agent: str
    interface: Interface


@dataclass
class _Rules:
    """(flow, message kind) -> key expressions, for one identity."""

    allowed: dict[tuple[str, str], set[str]] = field(default_factory=dict)

    def allow(self, flow: str, messages: tuple[str, ...], *keys: str) -> None:
        for message in messages:
            self.allowed.setdefault((flow, message), set()).update(keys)


def _adv(key: str, side: str) -> str:
    """The side channel of a durable topic's advanced publisher (pub) or subscriber (sub)."""
    return f"{key}/@adv/{side}/**"


def _publish(rules: _Rules, topic: Topic, key: str) -> None:
    rules.allow(INGRESS, ("put",), key)
    rules.allow(EGRESS, ("declare_subscriber",), key)  # who listens: lets the publisher route
    if topic.durable:
        channel = _adv(key, "pub")
        rules.allow(INGRESS, ("put", "declare_queryable", "liveliness_token"), channel)
        rules.allow(INGRESS, ("reply",), key, channel)  # history reaches late subscribers as replies
        rules.allow(EGRESS, ("query", "declare_subscriber", "declare_liveliness_subscriber"), channel)


def _subscribe(rules: _Rules, topic: Topic, key: str) -> None:
    rules.allow(INGRESS, ("declare_subscriber",), key)
    rules.allow(EGRESS, ("put",), key)
    if topic.durable:
        channel = _adv(key, "pub")
        rules.allow(INGRESS, ("declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"),
                    channel)
        rules.allow(INGRESS, ("liveliness_token",), _adv(key, "sub"))
        rules.allow(EGRESS, ("put", "liveliness_token", "declare_queryable"), channel)
        rules.allow(EGRESS, ("reply",), key, channel)


def _serve(rules: _Rules, key: str) -> None:
    rules.allow(INGRESS, ("declare_queryable", "reply"), key)
    rules.allow(EGRESS, ("query",), key)


def _call(rules: _Rules, key: str) -> None:
    rules.allow(INGRESS, ("query",), key)
    rules.allow(EGRESS, ("reply", "declare_queryable"), key)


def _liveliness(rules: _Rules, namespace: str, agent: str | None) -> None:
    everyone = f"{namespace}/" + RuntimeKeys.LIVELINESS.format(agent="*")
    if agent is not None:
        rules.allow(INGRESS, ("liveliness_token",), f"{namespace}/" + RuntimeKeys.LIVELINESS.format(agent=agent))
    rules.allow(INGRESS, ("declare_liveliness_subscriber", "liveliness_query"), everyone)
    rules.allow(EGRESS, ("liveliness_token", "reply"), everyone)


def _key(entry: Topic | Service, namespace: str, agent: str) -> str:
    """An entry's key as this agent uses it: its own name in ``{agent}``, any other field ``*``."""
    fields = {name: "*" for name in _placeholders(entry.suffix)}
    return entry.key(namespace, **{**fields, "agent": agent}) if fields else entry.key(namespace)


def _pattern(service: Service, namespace: str) -> str:
    return service.key(namespace, **{n: "*" for n in _placeholders(service.suffix)})


def _placeholders(suffix: str) -> list[str]:
    return [name for _, name, _, _ in string.Formatter().parse(suffix) if name]


def grant_rules(grant: Grant, namespace: str) -> _Rules:
    """Everything one identity may do as one agent."""
    rules = _Rules()
    face = grant.interface
    for topic in face.publishes:
        _publish(rules, topic, _key(topic, namespace, grant.agent))
    for topic in face.subscribes:
        _subscribe(rules, topic, topic.pattern(namespace))
    for service in face.serves:
        _serve(rules, _key(service, namespace, grant.agent))
        if _placeholders(service.suffix):  # asked for all at once (`cil status` gets <ns>/agents/*)
            rules.allow(EGRESS, ("query",), _pattern(service, namespace))
    for service in face.calls:
        _call(rules, _pattern(service, namespace))
    _liveliness(rules, namespace, grant.agent)
    return rules


def reader_rules(namespace: str, durable: list[Topic]) -> _Rules:
    """A reader (a recorder, `cil status`): every topic, the ``durable`` topics' history, who is up and
    what they declare; it writes nothing."""
    rules = _Rules()
    for topic in durable:  # their history channels, one by one
        _subscribe(rules, topic, topic.pattern(namespace))
    rules.allow(INGRESS, ("declare_subscriber",), f"{namespace}/**")  # a recorder takes the whole namespace
    rules.allow(EGRESS, ("put",), f"{namespace}/**")
    _call(rules, _pattern(RuntimeKeys.AGENT_INFO, namespace))
    _liveliness(rules, namespace, None)
    return rules


def access_control(grants: list[Grant], readers: list[str], namespace: str) -> dict[str, Any]:
    """Zenoh's ``access_control`` config: deny by default, one allow rule per (identity, flow, kind).

    ``grants`` are the system's configured and ``[security] attach`` identities; the durable topics
    a reader may recover are those their classes declare."""
    per_user: dict[str, list[_Rules]] = {}
    for grant in grants:
        per_user.setdefault(grant.user, []).append(grant_rules(grant, namespace))
    durable = sorted({t for g in grants for t in (*g.interface.publishes, *g.interface.subscribes) if t.durable},
                     key=lambda t: t.suffix)
    for user in readers:
        per_user.setdefault(user, []).append(reader_rules(namespace, durable))
    rules, subjects, policies = [], [], []
    for user, parts in sorted(per_user.items()):
        merged = _Rules()
        for part in parts:
            for (flow, message), keys in part.allowed.items():
                merged.allow(flow, (message,), *keys)
        ids = []
        for (flow, message), keys in sorted(merged.allowed.items()):
            rule_id = f"{user}-{flow}-{message}"
            rules.append({"id": rule_id, "permission": "allow", "flows": [flow], "messages": [message],
                          "key_exprs": sorted(keys)})
            ids.append(rule_id)
        subjects.append({"id": f"user-{user}", "usernames": [user]})
        policies.append({"rules": ids, "subjects": [f"user-{user}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}
