"""What a recorded key is: its catalog entry's facts, written into and read back from channel metadata.

Pure (no Zenoh): the recorder describes each new key once from the catalog it holds; the replayer
and ``cil bag info`` read the same facts back from a file's channel metadata and schemas, so a
recording says everything about its keys itself, a user's keys too, whatever is installed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from cil.runtime.catalog import Entry, relative_key

#: MCAP encodings of every channel and schema we write
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
#: name of the metadata record with the run's config, package version and namespace
METADATA_RUN = "cil.run"
#: name of the metadata record the recorder writes last: counts received and dropped per key
METADATA_LOSS = "cil.loss"


@dataclass(frozen=True)
class ChannelFacts:
    """A concrete key and what its catalog entry says about it (``suffix`` empty: nobody declares it)."""

    key: str
    relative: str
    suffix: str = ""
    schema_version: int = 0
    delivery: str = ""
    depth: int = 0
    droppable: bool = False
    durable: bool = False

    @classmethod
    def of(cls, key: str, namespace: str, entry: Entry | None) -> "ChannelFacts":
        relative = relative_key(key, namespace)
        if entry is None:
            return cls(key, relative)
        return cls(key, relative, entry.suffix, entry.message.version, entry.delivery.value, entry.depth,
                   entry.droppable, entry.durable)

    @classmethod
    def read(cls, key: str, metadata: dict[str, str]) -> "ChannelFacts":
        """The facts a recording's channel metadata holds (files from before ``depth`` was written: 0)."""
        return cls(key, metadata.get("key", key), metadata.get("topic", ""), int(metadata.get("schema_version") or 0),
                   metadata.get("delivery", ""), int(metadata.get("depth") or 0), metadata.get("droppable") == "true",
                   metadata.get("durable") == "true")

    @property
    def declared(self) -> bool:
        return bool(self.suffix)

    def metadata(self, namespace: str) -> dict[str, str]:
        return {"namespace": namespace, "key": self.relative, "topic": self.suffix,
                "schema_version": str(self.schema_version), "delivery": self.delivery,
                "depth": str(self.depth), "droppable": str(self.droppable).lower(),
                "durable": str(self.durable).lower()}


def schema_record(entry: Entry) -> tuple[str, bytes]:
    """(schema name, JSON Schema bytes) of a topic's message: what Foxglove types fields by."""
    return entry.message.name, json.dumps(entry.message.json_schema, sort_keys=True).encode()
