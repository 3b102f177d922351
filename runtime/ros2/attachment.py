"""The 33-byte attachment rmw_zenoh puts on every sample, and reads from every sample it takes.

Layout (``docs/design.md`` of ros2/rmw_zenoh, binary since rolling 0.6.0, jazzy 0.2.4, humble
0.1.2): int64 little-endian sequence number (per publisher), int64 little-endian source timestamp
in nanoseconds since the epoch, one byte giving the GID's length (16), then the publisher's 16-byte
GID. A ROS 2 subscriber drops a sample that lacks it, so every sample we put carries one, and a
sample from the other side without one is a fault to report, not to guess around.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

#: A publisher's global id is 16 bytes in rmw_zenoh (RMW_GID_STORAGE_SIZE on Zenoh).
GID_SIZE = 16
_HEAD = struct.Struct("<qqB")
#: The whole attachment: sequence number, timestamp, GID length, GID.
ATTACHMENT_SIZE = _HEAD.size + GID_SIZE


class AttachmentError(ValueError):
    """A sample's attachment is missing or is not rmw_zenoh's 33-byte form."""


@dataclass(frozen=True)
class Attachment:
    """What a sample's attachment says: which publisher sent it, its place in that publisher's
    sequence, and when it was sent (ns since the epoch, the sender's clock)."""

    sequence: int
    timestamp_ns: int
    gid: bytes

    def __post_init__(self) -> None:
        if len(self.gid) != GID_SIZE:
            raise AttachmentError(f"a GID is {GID_SIZE} bytes, not {len(self.gid)}")

    def encode(self) -> bytes:
        """The attachment's 33 bytes."""
        return _HEAD.pack(self.sequence, self.timestamp_ns, GID_SIZE) + self.gid


def decode_attachment(raw: bytes | bytearray | memoryview | None) -> Attachment:
    """The attachment of a sample (``bytes(sample.attachment)``, or None when it had none).

    Raises AttachmentError naming what is wrong: missing, shorter or longer than 33 bytes, or a
    GID length byte other than 16.
    """
    if raw is None:
        raise AttachmentError(f"the sample has no attachment (rmw_zenoh puts {ATTACHMENT_SIZE} bytes on every sample)")
    data = bytes(raw)
    if len(data) != ATTACHMENT_SIZE:
        raise AttachmentError(f"the attachment is {len(data)} bytes, not rmw_zenoh's {ATTACHMENT_SIZE}")
    sequence, timestamp_ns, gid_length = _HEAD.unpack_from(data)
    if gid_length != GID_SIZE:
        raise AttachmentError(f"the attachment's GID length byte is {gid_length}, not {GID_SIZE}")
    return Attachment(sequence, timestamp_ns, data[_HEAD.size:])
