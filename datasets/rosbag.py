"""A ROS 2 bag of ``sensor_msgs/msg/JointState`` messages, cut into demonstrations by time ranges.

The bag (a folder with ``metadata.yaml`` and its ``.mcap``, or the ``.mcap`` alone) is decoded by
the ``rosbags`` library (``pip install 'conceptual-imitation[ros2]'``), never by hand. A labels
CSV (``start,end,effect[,action]``, seconds) names each demonstration's time range; the frames
are the messages recorded in it, their joints picked by name (a JointState may list its joints in
any order). Times are the bag's record timestamps. A time of ``ABSOLUTE_AFTER_S`` or more is a Unix
time; a smaller one counts from the bag's first message (what ``ros2 bag info`` shows as its
start), the friendlier way to write them. A message at ``t`` is in a range when ``start <= t < end``.
"""

from __future__ import annotations

import bisect
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cil.behaviours.dataset import DEFAULT_JOINTS, DemoDataset
from cil.datasets.assemble import ConceptOfEffect, assemble, rate_of_steps
from cil.datasets.errors import dataset_error
from cil.datasets.tables import number, read_table

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import Connection

DEFAULT_TOPIC = "/joint_states"
JOINT_STATE = "sensor_msgs/msg/JointState"
#: times from here on (2001-09-09) are Unix times; below, seconds from the bag's first message
ABSOLUTE_AFTER_S = 1e9


@dataclass(frozen=True)
class Range:
    """One line of the labels file: a demonstration's time range (bag ns) and its labels."""

    line: int
    start_ns: int
    end_ns: int
    effect: str
    action: str


def read_ranges(path: Path, bag_start_ns: int) -> list[Range]:
    """The labels file's ranges, in its order: each with an effect, none overlapping another."""
    table = read_table(path, ("start", "end", "effect"), ("action",))
    ranges: list[Range] = []
    absolute_at: dict[bool, int] = {}
    for line, row in table.rows:
        start, end = (number(path, line, name, table.cell(row, name)) for name in ("start", "end"))
        effect = table.cell(row, "effect")
        if not effect:
            raise dataset_error(path, line, "no effect", "write the effect the demonstration produced (e.g. happy)")
        if end <= start:
            raise dataset_error(path, line, f"range {start:g}-{end:g} s ends before it starts",
                                "give start then a later end, in seconds")
        absolute = start >= ABSOLUTE_AFTER_S
        absolute_at.setdefault(absolute, line)
        if len(absolute_at) > 1:
            raise dataset_error(path, line, f"mixes Unix times (line {absolute_at[True]}) with times from the bag's "
                                f"first message (line {absolute_at[False]})",
                                "write every range one way: seconds from the bag's start, or Unix times "
                                f"(>= {ABSOLUTE_AFTER_S:g})")
        origin = 0 if absolute else bag_start_ns
        ranges.append(Range(line, origin + round(start * 1e9), origin + round(end * 1e9), effect,
                            table.cell(row, "action") or effect))
    if not ranges:
        raise dataset_error(path, table.header_line, "no ranges", "add one line start,end,effect per demonstration")
    ordered = sorted(ranges, key=lambda r: r.start_ns)
    for before, after in itertools.pairwise(ordered):
        if after.start_ns < before.end_ns:
            raise dataset_error(path, after.line, f"its range overlaps line {before.line}'s",
                                "make the ranges disjoint (one may end where the next starts)")
    return ranges


def _seconds(t_ns: int, bag_start_ns: int) -> str:
    return f"t={(t_ns - bag_start_ns) / 1e9:.3f}s"


def read_rosbag(path: str | Path, labels: str | Path, *, joints: Sequence[str] = DEFAULT_JOINTS,
                topic: str = DEFAULT_TOPIC, rate_hz: float | None = None,
                concept_of_effect: ConceptOfEffect | None = None) -> DemoDataset:
    """The demonstrations the ranges of ``labels`` cut out of the bag at ``path``, in the labels'
    order, each frame the positions of ``joints`` in one message of ``topic``; rate ``rate_hz`` or
    the median spacing of those messages."""
    path, labels, joints = Path(path), Path(labels), tuple(joints)
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.rosbag2 import ReaderError
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise dataset_error(path, None, f"reading a ROS 2 bag needs the rosbags library ({exc})",
                            "python3 -m pip install 'conceptual-imitation[ros2]'") from exc
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.LATEST)) as reader:
            connections = [c for c in reader.connections if c.topic == topic]
            if not connections:
                topics = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
                raise dataset_error(path, None, f"no topic {topic} in the bag (it has {topics})",
                                    "name the JointState topic (--topic)")
            if any(c.msgtype != JOINT_STATE for c in connections):
                raise dataset_error(path, None, f"{topic} carries {connections[0].msgtype}, not {JOINT_STATE}",
                                    f"name a topic of {JOINT_STATE} messages (--topic)")
            start_ns = reader.start_time
            ranges = read_ranges(labels, start_ns)
            frames, stamps = _cut(path, reader, connections, ranges, joints, start_ns)
    except (AnyReaderError, ReaderError, OSError) as exc:  # not a bag, a damaged one
        raise dataset_error(path, None, f"cannot read it as a ROS 2 bag ({type(exc).__name__}: {exc})",
                            "pass a rosbag2 folder (metadata.yaml and its .mcap) or its .mcap file") from exc
    for r, f in zip(ranges, frames):
        if not f:
            raise dataset_error(labels, r.line, f"no {topic} message in {_seconds(r.start_ns, start_ns)}.."
                                f"{_seconds(r.end_ns, start_ns)}", "correct the range, or delete the line")
    if rate_hz is None:
        steps = np.concatenate([np.diff(np.array(s, dtype=np.int64)) for s in stamps]) / 1e9
        if not len(steps):
            raise dataset_error(labels, None, "every range holds one message: no spacing to take a rate from",
                                "pass the rate (--rate)")
        rate_hz = rate_of_steps(steps)
    return assemble([np.array(f) for f in frames], [r.effect for r in ranges], [r.action for r in ranges], rate_hz,
                    joints, concept_of_effect)


def _cut(path: Path, reader: AnyReader, connections: list[Connection], ranges: list[Range], joints: tuple[str, ...],
         start_ns: int) -> tuple[list[list[np.ndarray]], list[list[int]]]:
    """Each range's frames and their record times, from one pass over the topic's messages."""
    ordered = sorted(range(len(ranges)), key=lambda i: ranges[i].start_ns)
    starts = [ranges[i].start_ns for i in ordered]
    frames: list[list[np.ndarray]] = [[] for _ in ranges]
    stamps: list[list[int]] = [[] for _ in ranges]
    columns: dict[tuple[str, ...], list[int]] = {}
    for connection, t_ns, raw in reader.messages(connections=connections):
        k = bisect.bisect_right(starts, t_ns) - 1
        if k < 0 or t_ns >= ranges[ordered[k]].end_ns:
            continue
        message = reader.deserialize(raw, connection.msgtype)
        names = tuple(message.name)
        if names not in columns:
            missing = [j for j in joints if j not in names]
            if missing:
                raise dataset_error(path, _seconds(t_ns, start_ns), f"a JointState lacks joint(s) {missing} "
                                    f"(it names {list(names)})", "name the joints the bag holds (--joints)")
            columns[names] = [names.index(j) for j in joints]
        position = np.asarray(message.position, dtype=np.float64)
        if len(position) != len(names):
            raise dataset_error(path, _seconds(t_ns, start_ns), f"a JointState names {len(names)} joints but holds "
                                f"{len(position)} positions", "record JointState messages with one position per name")
        frame = position[columns[names]]
        if not np.isfinite(frame).all():
            bad = [j for j, v in zip(joints, frame) if not np.isfinite(v)]
            raise dataset_error(path, _seconds(t_ns, start_ns), f"joint(s) {bad} are NaN or inf",
                                "cut the range around the frames without a position")
        frames[ordered[k]].append(frame)
        stamps[ordered[k]].append(t_ns)
    return frames, stamps
