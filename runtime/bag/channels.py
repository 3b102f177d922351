"""What a recorded key is: its topic in ``runtime.schemas``, its schema, its channel metadata.

Pure (no Zenoh): the recorder asks it once per new key, the replayer and ``cil bag info`` read
the same facts back from a file's channel metadata.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import lru_cache

from cil.messages import Keys
from cil.runtime.schemas import RuntimeKeys, Topic

#: MCAP encodings of every channel and schema we write
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
#: name of the metadata record with the run's config, package version and namespace
METADATA_RUN = "cil.run"
#: name of the metadata record the recorder writes last: counts received and dropped per key
METADATA_LOSS = "cil.loss"


@dataclass(frozen=True)
class KeyInfo:
    """A concrete key expression and what ``runtime.schemas`` says about it (topic None: unknown key)."""

    key: str
    relative: str
    topic: Topic | None

    @property
    def droppable(self) -> bool:
        """Only keys the schema marks droppable (camera streams) may lose samples in a recording."""
        return self.topic is not None and self.topic.droppable

    @property
    def durable(self) -> bool:
        return self.topic is not None and self.topic.durable

    def channel_metadata(self, namespace: str) -> dict[str, str]:
        topic = self.topic
        return {"namespace": namespace, "key": self.relative,
                "topic": "" if topic is None else topic.suffix,
                "delivery": "" if topic is None else topic.delivery.value,
                "droppable": str(self.droppable).lower(), "durable": str(self.durable).lower()}


def _topics() -> list[Topic]:
    """The application's topics and the runtime's own (errors, the run's state)."""
    return [topic for _, topic in Keys.topics()] + [v for v in vars(RuntimeKeys).values() if isinstance(v, Topic)]


@lru_cache(maxsize=None)
def _patterns() -> tuple[tuple[re.Pattern[str], Topic], ...]:
    out = []
    for topic in _topics():
        parts = re.split(r"({[^}]+})", topic.suffix)
        regex = "".join("[^/]+" if p.startswith("{") else re.escape(p) for p in parts)
        out.append((re.compile(f"^{regex}$"), topic))
    return tuple(out)


def relative_key(key: str, namespace: str) -> str:
    """``<ns>/body/joint_states`` -> ``body/joint_states``; keys outside the namespace stay whole."""
    prefix = f"{namespace}/"
    return key[len(prefix):] if key.startswith(prefix) else key


def describe_key(key: str, namespace: str) -> KeyInfo:
    """The topic of ``key`` in ``namespace`` (None when no topic of the schema module matches)."""
    relative = relative_key(key, namespace)
    if relative != key:
        for regex, topic in _patterns():
            if regex.match(relative):
                return KeyInfo(key, relative, topic)
    return KeyInfo(key, relative, None)


def durable_topics() -> list[Topic]:
    return [topic for topic in _topics() if topic.durable]


@lru_cache(maxsize=None)
def schema_of(topic: Topic) -> tuple[str, bytes]:
    """(schema name, JSON Schema bytes) of a topic's message model: what Foxglove types fields by."""
    model = topic.message
    return f"cil.{model.__name__}", json.dumps(model.model_json_schema(), sort_keys=True).encode()
