"""Render a catalog as the wire format: keys, queue policies, who plays which role, message fields.

`cil keys` prints it, for a config's classes or a live system's agents; docs/wire.md's tables are
this rendering of the shipped configs' catalog (a test keeps them equal). Field types are read
from the messages' JSON Schemas, not from Python, so a live system's messages, a user's too, read
the same way, and a client in another language reads the facts the receivers enforce.
"""

from __future__ import annotations

import json
from typing import Any

from cil.runtime.catalog import Catalog, Entry
from cil.runtime.interface import RUNTIME_PUBLISHES, RUNTIME_SERVES
from cil.runtime.schemas import MessageSchema, RuntimeKeys

_SCALARS = {"string": "str", "integer": "int", "number": "float", "boolean": "bool", "null": "None"}
_RUNTIME_OWN = {("publishes", t.suffix) for t in RUNTIME_PUBLISHES} | {("serves", s.suffix) for s in RUNTIME_SERVES}


def type_text(schema: dict[str, Any]) -> str:
    """A JSON Schema as a reader of any language reads it: ``str matching ^[a-z]...$``, ``float | None``."""
    if "$ref" in schema:
        return schema["$ref"].rpartition("/")[2]
    if "anyOf" in schema:
        return " | ".join(type_text(s) for s in schema["anyOf"])
    if "const" in schema:
        return f"Literal[{schema['const']!r}]"
    if "enum" in schema:
        return "Literal[" + ", ".join(repr(v) for v in schema["enum"]) + "]"
    kind = schema.get("type")
    if kind == "array":
        if "prefixItems" in schema:
            return "tuple[" + ", ".join(type_text(s) for s in schema["prefixItems"]) + "]"
        return f"tuple[{type_text(schema.get('items', {}))}, ...]"
    if kind == "object":
        values = schema.get("additionalProperties", True)
        return f"dict[str, {type_text(values) if isinstance(values, dict) else 'Any'}]"
    if kind in _SCALARS:
        pattern = schema.get("pattern")
        return _SCALARS[kind] + (f" matching {pattern}" if pattern else "")
    return "Any"


def fields_text(schema: MessageSchema) -> str:
    """`name`: type, for each field of a message, in declaration order."""
    properties = schema.json_schema.get("properties", {})
    return ", ".join(f"`{name}`: {type_text(field)}" for name, field in properties.items())


def publisher_qos(entry: Entry) -> str:
    """What a foreign publisher must set on this key (docs/wire.md says why)."""
    if entry.droppable:
        return "DROP allowed"
    return "BLOCK, advanced publisher with cache" if entry.durable else "BLOCK"


def _who(entry: Entry, role: str) -> str:
    if (role, entry.suffix) in _RUNTIME_OWN:
        return "every agent, on its own `<agent>`"
    names = entry.players.get(role, ())
    return ", ".join(sorted(names)) if names else "-"


def _names(catalog: Catalog) -> dict[str, str]:
    """Schema name -> how the tables call it: the class name, or the whole name where two share one."""
    names = {s.name for e in catalog.entries() for s in e.schemas}
    short = {n: n.rpartition(".")[2] for n in names}
    taken = list(short.values())
    return {n: s if taken.count(s) == 1 else n for n, s in short.items()}


def render(catalog: Catalog, namespace: str = "<ns>") -> str:
    """The key tables, with who publishes and reads each key, and every message's fields."""
    name = _names(catalog)

    def key(entry: Entry) -> str:
        return f"`{namespace}/{entry.suffix.format(agent='<agent>')}`"

    lines = ["| key | message | delivery | publish with | published by | subscribed by | what |",
             "|---|---|---|---|---|---|---|"]
    for topic in catalog.topics():
        lines.append(f"| {key(topic)} | {name[topic.message.name]} | {topic.delivery.value} ({topic.depth})"
                     f"{', may drop' if topic.droppable else ''}{', durable' if topic.durable else ''} | "
                     f"{publisher_qos(topic)} | {_who(topic, 'publishes')} | {_who(topic, 'subscribes')} | "
                     f"{topic.doc} |")
    lines += ["", "| queryable | request | reply | served by | called by | what |", "|---|---|---|---|---|---|"]
    for service in catalog.services():
        lines.append(f"| {key(service)} | {name[service.request.name]} | {name[service.reply.name]} | "
                     f"{_who(service, 'serves')} | {_who(service, 'calls')} | {service.doc} |")
    lines += ["", f"Liveliness token per agent: `{namespace}/{RuntimeKeys.LIVELINESS.format(agent='<agent>')}`", "",
              "Messages:", ""]
    schemas = {s.name: s for e in catalog.entries() for s in e.schemas}
    for schema_name in sorted(schemas, key=lambda n: (name[n], n)):
        lines.append(f"- **{name[schema_name]}**: {fields_text(schemas[schema_name])}")
    if catalog.problems:
        lines += ["", "Left out (their declarations disagree with another agent's):", "",
                  *(f"- {p}" for p in catalog.problems)]
    return "\n".join(lines)


def render_json(catalog: Catalog) -> str:
    """The catalog with its JSON Schemas whole, for programs (`cil keys --json`)."""
    return json.dumps(catalog.to_json(), indent=1)
