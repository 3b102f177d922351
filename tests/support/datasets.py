"""One dataset written in each format cil.datasets reads, as a user's tools would write it: floats
with ``repr`` (they read back bit for bit), a ROS 2 bag by rosbags' own writer and serializer."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from cil.behaviours.dataset import DemoDataset
from cil.behaviours.lesson import default_lesson

BAG_START_NS = 1_700_000_000_000_000_000  # a Unix time, as a bag recorded on a robot has
GAP_S = 1.0  # between two demonstrations in the bag: messages of no demonstration


@functools.cache
def recorded() -> DemoDataset:
    """The demonstrations every format holds in these tests: 2 per action of Table I, seed 0 (2 s)."""
    from cil.sim.recording import record_dataset

    return record_dataset(per_action=2, seed=0)


def lesson_concept(effect: str) -> str:
    """What cil's commands pass as ``concept_of_effect``: the default lesson's (Table I) concept of an effect."""
    return default_lesson().entry_for_effect(effect).name


def assert_same_demonstrations(read: DemoDataset, original: DemoDataset) -> None:
    """Bit for bit the same frames, in the same order, with the same labels, rate and joints."""
    assert len(read) == len(original)
    for k, (x, y) in enumerate(zip(read.sequences, original.sequences)):
        assert x.dtype == np.float64 and np.array_equal(x, y), f"demonstration {k} differs"
    assert (read.action, read.effect, read.concept) == (original.action, original.effect, original.concept)
    assert (read.rate_hz, read.joints) == (original.rate_hz, original.joints)


def demo_name(k: int) -> str:
    return f"demo{k:03d}.csv"


def write_csv_folder(dataset: DemoDataset, folder: Path, times: bool = False) -> Path:
    """One CSV per demonstration (``t`` first when ``times``) and labels.csv, in the dataset's order."""
    folder.mkdir(parents=True, exist_ok=True)
    labels = ["file,effect,action"]
    for k, x in enumerate(dataset.sequences):
        header = (["t"] if times else []) + list(dataset.joints)
        rows = [",".join(([repr(i / dataset.rate_hz)] if times else []) + [repr(float(v)) for v in frame])
                for i, frame in enumerate(x)]
        (folder / demo_name(k)).write_text("\n".join([",".join(header), *rows]) + "\n", encoding="utf-8")
        labels.append(f"{demo_name(k)},{dataset.effect[k]},{dataset.action[k]}")
    (folder / "labels.csv").write_text("\n".join(labels) + "\n", encoding="utf-8")
    return folder


def write_ts(dataset: DemoDataset, path: Path) -> Path:
    """A UEA/UCR .ts file: one case per demonstration, its action as the class label."""
    classes = sorted(set(dataset.action))
    lines = ["# written by the test suite", "@problemName demos", "@timeStamps false", "@missing false",
             f"@univariate {'true' if len(dataset.joints) == 1 else 'false'}", f"@dimensions {len(dataset.joints)}",
             "@equalLength false", f"@classLabel true {' '.join(classes)}", "@data"]
    for x, action in zip(dataset.sequences, dataset.action):
        lines.append(":".join(",".join(repr(float(v)) for v in x[:, d]) for d in range(x.shape[1])) + f":{action}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def write_rosbag(dataset: DemoDataset, bag: Path, labels: Path, extra_joints: tuple[str, ...] = ("HeadYaw",),
                 absolute: bool = False) -> tuple[Path, Path]:
    """A rosbag2 folder (MCAP) of JointState messages on /joint_states: the demonstrations one after
    the other, ``GAP_S`` apart, each message naming ``extra_joints`` first and the dataset's joints
    reversed (a reader must pick them by name); and the labels CSV of their time ranges."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    joint_state, header, stamp = (store.types[t] for t in (
        "sensor_msgs/msg/JointState", "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    period_ns = round(1e9 / dataset.rate_hz)
    names = [*extra_joints, *reversed(dataset.joints)]
    rows = ["start,end,effect,action"]
    t_ns = BAG_START_NS
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection("/joint_states", joint_state.__msgtype__, typestore=store)
        for x, effect, action in zip(dataset.sequences, dataset.effect, dataset.action):
            first = t_ns
            for frame in x:
                position = np.concatenate([np.zeros(len(extra_joints)), frame[::-1]])
                message = joint_state(header=header(stamp=stamp(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id=""),
                                      name=names, position=position, velocity=np.zeros(0), effort=np.zeros(0))
                writer.write(connection, t_ns, store.serialize_cdr(message, joint_state.__msgtype__))
                t_ns += period_ns
            # half a period either side: a Unix time in float seconds is only good to a microsecond
            origin = (0 if absolute else BAG_START_NS) + period_ns // 2
            rows.append(f"{(first - origin) / 1e9!r},{(t_ns - origin) / 1e9!r},{effect},{action}")
            t_ns += round(GAP_S * 1e9)
            # a message between demonstrations, of other joints: no range holds it, nothing reads it
            between = joint_state(header=header(stamp=stamp(sec=0, nanosec=0), frame_id=""), name=list(extra_joints),
                                  position=np.zeros(len(extra_joints)), velocity=np.zeros(0), effort=np.zeros(0))
            writer.write(connection, t_ns - round(GAP_S * 1e9) // 2,
                         store.serialize_cdr(between, joint_state.__msgtype__))
    labels.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return bag, labels
