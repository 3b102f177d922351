"""ROS 2 message types for the wire: CDR bytes and RIHS01 type hashes, from rosbags.

Nothing here is hand-written serialization: rosbags' typestores hold the standard interfaces of
each distribution (``sensor_msgs``, ``std_msgs``, ...) and compute CDR and RIHS01 hashes (REP 2011)
for them. Interface packages that are not in rosbags' stores (``naoqi_bridge_msgs``, the NAO
driver's) are registered from the ``.msg`` files shipped in ``definitions/`` (one
``<package>/msg/<Name>.msg`` each, verbatim from the package's repository) and from any folders a
caller adds in the same layout. rosbags is the ``ros2`` extra: it is imported when an
``Interfaces`` is made, never with this module.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, get_args

from cil.runtime.ros2.names import NO_TYPE_HASH

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

#: The distributions whose keys we can write, and the rosbags store that has their interfaces.
Distribution = Literal["humble", "iron", "jazzy", "kilted", "rolling"]
DISTRIBUTIONS: frozenset[str] = frozenset(get_args(Distribution))
_STORES: dict[str, str] = {"humble": "ROS2_HUMBLE", "iron": "ROS2_IRON", "jazzy": "ROS2_JAZZY",
                           "kilted": "ROS2_KILTED", "rolling": "LATEST"}
#: Distributions whose rmw_zenoh puts no type hash in keys and tokens.
_NO_HASH = frozenset({"humble"})
#: The types of the topics a NAO's naoqi_driver2 publishes and takes (the robot's side and a stand-in
#: for it speak the same ones).
JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_ANGLES = "naoqi_bridge_msgs/msg/JointAnglesWithSpeed"
HEAD_TOUCH = "naoqi_bridge_msgs/msg/HeadTouch"
IMAGE = "sensor_msgs/msg/Image"
STRING = "std_msgs/msg/String"
#: The interface packages shipped with this module (those rosbags' stores lack).
SHIPPED = Path(__file__).with_name("definitions")


class CdrError(ValueError):
    """A payload is not a CDR encoding of the type it was read as (truncated, corrupt, wrong type)."""


def msg_files(folder: Path) -> dict[str, Path]:
    """``<package>/msg/<Name>.msg`` files under ``folder``, by type name ``<package>/msg/<Name>``."""
    return {f"{p.parent.parent.name}/msg/{p.stem}": p for p in sorted(folder.glob("*/msg/*.msg"))}


class Interfaces:
    """The message types of one ROS 2 distribution, with the shipped and given extra packages.

    ``Interfaces("jazzy").type_hash("sensor_msgs/msg/JointState")`` is the RIHS01 hash a Jazzy
    node puts in that topic's key; ``Interfaces("humble")`` answers ``TypeHashNotSupported``.
    Each instance has its own typestore, so registering extra types touches no other.
    """

    def __init__(self, distribution: str = "jazzy", extra: Iterable[Path] = ()) -> None:
        if distribution not in DISTRIBUTIONS:
            raise ValueError(f"Unknown ROS 2 distribution {distribution!r}: one of {sorted(DISTRIBUTIONS)}")
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        self.distribution = distribution
        self._store: Typestore = get_typestore(getattr(Stores, _STORES[distribution]))
        types: dict[str, Any] = {}
        for folder in (SHIPPED, *extra):
            for name, path in msg_files(folder).items():
                types.update(get_types_from_msg(path.read_text(), name))
        self._store.register(types)

    def knows(self, typename: str) -> bool:
        """Whether ``typename`` (``<package>/msg/<Name>``) is among this distribution's types."""
        return typename in self._store.types

    def _checked(self, typename: str) -> str:
        if not self.knows(typename):
            raise KeyError(f"ROS 2 type {typename!r} is not in rosbags' {self.distribution} store nor in the "
                           f"shipped or given interface folders")
        return typename

    def type_hash(self, typename: str) -> str:
        """The type-hash slot of keys and tokens: ``RIHS01_<64 hex>`` or Humble's ``TypeHashNotSupported``."""
        self._checked(typename)
        return NO_TYPE_HASH if self.distribution in _NO_HASH else self._store.hash_rihs01(typename)

    def new(self, typename: str, **fields: Any) -> Any:
        """A message of ``typename`` (rosbags' dataclass; arrays of numbers are numpy arrays)."""
        return self._store.types[self._checked(typename)](**fields)

    def encode(self, message: Any, typename: str) -> bytes:
        """The message as CDR, little-endian, with its 4-byte encapsulation header (``00 01 00 00``)."""
        return bytes(self._store.serialize_cdr(message, self._checked(typename)))

    def decode(self, payload: bytes | bytearray | memoryview, typename: str) -> Any:
        """The message a CDR payload holds; CdrError when it is truncated or not of ``typename``."""
        from rosbags.serde import SerdeError

        try:
            return self._store.deserialize_cdr(bytes(payload), self._checked(typename))
        except (SerdeError, ValueError, IndexError, UnicodeDecodeError) as exc:
            raise CdrError(f"payload of {len(payload)} bytes is not a CDR {typename}: {exc}") from exc
