"""MCAP files: a writer fast enough to keep up with the bus, and a reader that refuses bad files clearly.

``mcap.writer.Writer.add_message`` builds a record object and writes it field by field: about
13 us per message here, which would cap a recorder near 75k messages/s. ``BagWriter.add_batch``
writes the same Message record with one ``struct.pack`` into the writer's current chunk and
keeps the writer's own statistics and message index, so chunking, compression, the summary and
the indexes stay the library's (``mcap`` is pinned to 1.6.x, whose private fields it uses; a
test reads every file it writes back with ``mcap.reader``).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, MessageIndex, Schema
from mcap.summary import Summary
from mcap.writer import CompressionType, Writer

_OPCODE_MESSAGE = 0x05
_MESSAGE_FIXED = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")
_MAGIC = b"\x89MCAP0\r\n"

COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


class BagError(ValueError):
    """A file that is not a complete, readable MCAP recording; the message says which and why."""


class BagWriter(Writer):
    """``mcap.writer.Writer`` with a batched, cheaper path for messages."""

    def add_batch(self, batch: list[tuple[int, int, bytes, int]]) -> None:
        """Add ``(channel_id, log_time_ns, data, publish_time_ns)`` messages, in order."""
        stats = self._Writer__statistics  # type: ignore[attr-defined]
        chunk = self._Writer__chunk_builder  # type: ignore[attr-defined]
        if chunk is None:  # an unchunked file: the library's own path
            for channel_id, log_time, data, publish_time in batch:
                self.add_message(channel_id, log_time, data, publish_time)
            return
        limit = self._Writer__chunk_size  # type: ignore[attr-defined]
        counts = stats.channel_message_counts
        pack = _MESSAGE_HEADER.pack
        for channel_id, log_time, data, publish_time in batch:
            if stats.message_count == 0:
                stats.message_start_time = log_time
            elif log_time < stats.message_start_time:
                stats.message_start_time = log_time
            if log_time > stats.message_end_time:
                stats.message_end_time = log_time
            stats.message_count += 1
            counts[channel_id] += 1
            if chunk.num_messages == 0:
                chunk.message_start_time = chunk.message_end_time = log_time
            else:
                chunk.message_start_time = min(chunk.message_start_time, log_time)
                chunk.message_end_time = max(chunk.message_end_time, log_time)
            buffer = chunk.record_writer._buffer
            index = chunk.message_indices.get(channel_id)
            if index is None:
                index = chunk.message_indices[channel_id] = MessageIndex(channel_id=channel_id, records=[])
            index.records.append((log_time, buffer.tell()))
            chunk.num_messages += 1
            buffer.write(pack(_OPCODE_MESSAGE, _MESSAGE_FIXED + len(data), channel_id, 0, log_time, publish_time))
            buffer.write(data)
            if buffer.tell() > limit:
                self._Writer__finalize_chunk()  # type: ignore[attr-defined]


@dataclass(frozen=True)
class BagSummary:
    """What a complete recording's summary section says."""

    path: Path
    summary: Summary
    metadata: dict[str, dict[str, str]]

    @property
    def channels(self) -> dict[int, Channel]:
        return self.summary.channels

    @property
    def schemas(self) -> dict[int, Schema]:
        return self.summary.schemas


def _check_magic(fh: IO[bytes], path: Path) -> None:
    head = fh.read(len(_MAGIC))
    if head != _MAGIC:
        raise BagError(f"{path}: not an MCAP file (it does not start with the MCAP magic bytes)")
    fh.seek(-len(_MAGIC), 2)
    if fh.read(len(_MAGIC)) != _MAGIC:
        raise BagError(f"{path}: truncated MCAP file (no end magic: the recording was not finished; "
                       "was the recorder killed?)")
    fh.seek(0)


def read_summary(path: Path) -> BagSummary:
    """The summary and metadata of a complete recording, or ``BagError`` saying what is wrong."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            _check_magic(fh, path)
            reader = make_reader(fh)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise BagError(f"{path}: MCAP file without a summary section or statistics (written by another "
                               "tool?); cil needs its summary to seek")
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    except FileNotFoundError as exc:
        raise BagError(f"{path}: no such file") from exc
    except OSError as exc:
        raise BagError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    except BagError:
        raise
    except (McapError, ValueError, KeyError, IndexError, struct.error, EOFError) as exc:
        raise BagError(f"{path}: corrupt MCAP file ({type(exc).__name__}: {exc})") from exc
    return BagSummary(path, summary, metadata)


def iter_messages(path: Path, topics: list[str] | None = None,
                  in_order: bool = True) -> Iterator[tuple[Channel, Message]]:
    """Every message of a complete recording (in log-time order unless told; chunk CRCs checked)."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            _check_magic(fh, path)
            reader = make_reader(fh, validate_crcs=True)
            for _, channel, message in reader.iter_messages(topics=topics, log_time_order=in_order):
                yield channel, message
    except BagError:
        raise
    except OSError as exc:
        raise BagError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    except Exception as exc:  # zstd/lz4 and struct errors from a damaged chunk, CRC mismatches
        raise BagError(f"{path}: corrupt MCAP file ({type(exc).__name__}: {exc})") from exc
