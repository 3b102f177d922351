"""Render the wire format (keys, queue policies, message fields) from ``runtime.schemas``.

`cil keys` prints it; docs/wire.md's key table was produced by it, so a client in another
language reads the same facts the Python code enforces.
"""

from __future__ import annotations

import types
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel

from cil.runtime.agent import agent_classes
from cil.runtime.interface import RUNTIME_PUBLISHES, RUNTIME_SERVES, roles_by_key
from cil.messages import Keys
from cil.runtime.schemas import Message, RuntimeKeys, Topic


def type_text(ann: Any) -> str:
    """A field's type as a reader of any language reads it: ``str matching ^[a-z]...$``, ``float | None``."""
    origin, args = get_origin(ann), get_args(ann)
    if origin is Annotated:
        base, *metadata = args
        pattern = next((m.pattern for m in metadata if getattr(m, "pattern", None)), None)
        return type_text(base) + (f" matching {pattern}" if pattern else "")
    if origin in (Union, types.UnionType):
        return " | ".join(type_text(a) for a in args)
    if origin is Literal:
        return "Literal[" + ", ".join(repr(a) for a in args) + "]"
    if origin is not None:
        return f"{getattr(origin, '__name__', str(origin))}[{', '.join(type_text(a) for a in args)}]"
    if ann is Ellipsis:
        return "..."
    if ann is type(None):
        return "None"
    return ann.__name__ if isinstance(ann, type) else str(ann).replace("typing.", "")


def _fields(model: type[BaseModel]) -> str:
    return ", ".join(f"`{name}`: {type_text(field.annotation)}" for name, field in model.model_fields.items())


def publisher_qos(topic: Topic) -> str:
    """What a foreign publisher must set on this key (docs/wire.md says why)."""
    if topic.droppable:
        return "DROP allowed"
    return "BLOCK, advanced publisher with cache" if topic.durable else "BLOCK"


def render(namespace: str = "<ns>") -> str:
    """The key tables, with which agent classes publish and read each key (their declarations)."""
    roles = roles_by_key(agent_classes())
    runtime_own = {("publishes", t) for t in RUNTIME_PUBLISHES} | {("serves", s) for s in RUNTIME_SERVES}

    def who(entry: object, role: str) -> str:
        if (role, entry) in runtime_own:
            return "every agent, on its own `<agent>`"
        names = roles.get(entry, {}).get(role, [])
        return ", ".join(sorted(names)) if names else "-"

    lines = ["| key | message | delivery | publish with | published by | subscribed by | what |",
             "|---|---|---|---|---|---|---|"]
    for _, topic in Keys.topics():
        lines.append(f"| `{topic.key(namespace, agent='<agent>')}` | {topic.message.__name__} | "
                     f"{topic.delivery.value} ({topic.depth}){', may drop' if topic.droppable else ''}"
                     f"{', durable' if topic.durable else ''} | {publisher_qos(topic)} | {who(topic, 'publishes')} | "
                     f"{who(topic, 'subscribes')} | {topic.doc} |")
    lines += ["", "| queryable | request | reply | served by | called by | what |", "|---|---|---|---|---|---|"]
    for _, service in Keys.services():
        lines.append(f"| `{service.key(namespace, agent='<agent>')}` | {service.request.__name__} | "
                     f"{service.reply.__name__} | {who(service, 'serves')} | {who(service, 'calls')} | "
                     f"{service.doc} |")
    lines += ["", f"Liveliness token per agent: `{namespace}/{RuntimeKeys.LIVELINESS.format(agent='<agent>')}`", "",
              "Messages:", ""]
    seen: set[type] = set()
    for _, topic in Keys.topics():
        seen.add(topic.message)
    for _, service in Keys.services():
        seen.update((service.request, service.reply))
    for model in sorted(seen, key=lambda m: m.__name__):
        if issubclass(model, Message):
            lines.append(f"- **{model.__name__}**: {_fields(model)}")
    return "\n".join(lines)
