"""`cil bag info`: what a recording holds, as `ros2 bag info` and `mcap info` show it.

Everything said about a key comes from the file: its schema's name from the schema record, its
policy from the channel metadata (``runtime.bag.channels``), so a user's keys read the same.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from cil.runtime.bag.channels import METADATA_LOSS, METADATA_RUN, ChannelFacts
from cil.runtime.bag.mcapio import BagSummary, iter_messages, read_summary


@dataclass
class ChannelInfo:
    key: str
    message_type: str
    policy: str
    count: int = 0
    bytes: int = 0
    first_ns: int = 0
    last_ns: int = 0

    @property
    def frequency_hz(self) -> float:
        span = (self.last_ns - self.first_ns) / 1e9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class BagInfo:
    path: Path
    file_bytes: int
    start_ns: int
    end_ns: int
    messages: int
    compression: str
    channels: list[ChannelInfo]
    metadata: dict[str, dict[str, str]]

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9


def bag_info(path: Path) -> BagInfo:
    """Read a recording's summary, then its messages once for per-channel bytes and rates."""
    summary: BagSummary = read_summary(path)
    schemas = summary.schemas
    per_channel = {cid: ChannelInfo(ch.topic, schemas[ch.schema_id].name if ch.schema_id in schemas else "(none)",
                                    policy(ChannelFacts.read(ch.topic, dict(ch.metadata))))
                   for cid, ch in summary.channels.items()}
    for channel, message in iter_messages(path, in_order=False):
        info = per_channel[channel.id]
        if info.count == 0 or message.log_time < info.first_ns:
            info.first_ns = message.log_time
        info.last_ns = max(info.last_ns, message.log_time)
        info.count += 1
        info.bytes += len(message.data)
    stats = summary.summary.statistics
    compression = sorted({c.compression or "none" for c in summary.summary.chunk_indexes}) or ["none"]
    return BagInfo(Path(path), Path(path).stat().st_size, stats.message_start_time, stats.message_end_time,
                   stats.message_count, "/".join(compression),
                   sorted(per_channel.values(), key=lambda c: c.key), summary.metadata)


def policy(facts: ChannelFacts) -> str:
    """``lossless(4096),durable``; ``-`` for a key nobody declared."""
    if not facts.declared:
        return "-"
    return (f"{facts.delivery}({facts.depth})" + (",may-drop" if facts.droppable else "")
            + (",durable" if facts.durable else ""))


def _time(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + " UTC"


def render(info: BagInfo) -> str:
    run = info.metadata.get(METADATA_RUN, {})
    dropped = json.loads(info.metadata.get(METADATA_LOSS, {}).get("dropped", "{}"))
    lines = [
        f"file:        {info.path} ({info.file_bytes / 1e6:.2f} MB, {info.compression})",
        f"namespace:   {run.get('namespace', '?')}   cil {run.get('version', '?')}",
        f"duration:    {info.duration_s:.3f} s",
        f"start:       {_time(info.start_ns)}",
        f"end:         {_time(info.end_ns)}",
        f"messages:    {info.messages} on {len(info.channels)} channels",
        f"dropped:     {', '.join(f'{k} {n}' for k, n in sorted(dropped.items())) or 'none'}",
        "",
    ]
    width = max([len(c.key) for c in info.channels] + [3])
    type_width = max([len(c.message_type) for c in info.channels] + [4])
    lines.append(f"{'KEY':<{width}}  {'TYPE':<{type_width}}  {'COUNT':>8}  {'HZ':>8}  {'BYTES':>12}  POLICY")
    for c in info.channels:
        lines.append(f"{c.key:<{width}}  {c.message_type:<{type_width}}  {c.count:>8}  {c.frequency_hz:>8.2f}  "
                     f"{c.bytes:>12}  {c.policy}")
    return "\n".join(lines)
