"""A ROS 2 bag written by rosbags (MCAP storage, its CDR serializer) cut into the demonstrations it
was written from, bit for bit, by ranges relative to the bag's start or in Unix time; each error
names the bag or the labels line, and the fix."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cil.behaviours.dataset import DemoDataset
from cil.datasets import DatasetError, read_dataset
from tests.support.datasets import BAG_START_NS, assert_same_demonstrations, lesson_concept, recorded, write_rosbag


@pytest.fixture(scope="module")
def dataset() -> DemoDataset:
    return recorded()


@pytest.fixture(scope="module")
def small() -> DemoDataset:
    d = recorded()
    return DemoDataset(d.sequences[:3], d.action[:3], d.concept[:3], d.effect[:3], d.rate_hz, d.seed, d.joints)


@pytest.mark.parametrize("absolute", [False, True], ids=["from-bag-start", "unix-time"])
def test_a_bag_reads_back_as_the_npz(dataset, tmp_path, absolute):
    bag, labels = write_rosbag(dataset, tmp_path / "bag", tmp_path / "ranges.csv", absolute=absolute)
    dataset.save(tmp_path / "demos.npz")
    read = read_dataset(bag, labels=labels, concept_of_effect=lesson_concept)
    assert_same_demonstrations(read, read_dataset(tmp_path / "demos.npz"))
    # the .mcap alone reads the same
    assert_same_demonstrations(read_dataset(bag / "bag.mcap", labels=labels, concept_of_effect=lesson_concept), read)


def test_the_joints_are_picked_by_name_in_the_callers_order(small, tmp_path):
    bag, labels = write_rosbag(small, tmp_path / "bag", tmp_path / "ranges.csv")
    read = read_dataset(bag, labels=labels, joints=("RElbowRoll", "HeadYaw"), rate_hz=10.0)
    assert read.joints == ("RElbowRoll", "HeadYaw") and read.rate_hz == 10.0
    assert np.array_equal(read.sequences[0], np.stack([small.sequences[0][:, 3], np.zeros(len(small.sequences[0]))], 1))


def _error(bag: Path, labels: Path, **kwargs) -> str:
    with pytest.raises(DatasetError) as caught:
        read_dataset(bag, labels=labels, **kwargs)
    return str(caught.value)


def test_a_message_without_a_requested_joint_is_named_with_its_time(small, tmp_path):
    bag, labels = write_rosbag(small, tmp_path / "bag", tmp_path / "ranges.csv")
    message = _error(bag, labels, joints=("RShoulderPitch", "LElbowRoll"))
    assert message.startswith(f"{bag}:t=0.000s: a JointState lacks joint(s) ['LElbowRoll'] (it names ['HeadYaw', "
                              "'RElbowRoll', 'RElbowYaw', 'RShoulderRoll', 'RShoulderPitch']); name the joints the bag "
                              "holds (--joints)")


def test_a_nan_position_is_named_with_its_time(small, tmp_path):
    broken = [x.copy() for x in small.sequences]
    broken[1][2, 0] = np.nan
    bag, labels = write_rosbag(DemoDataset(tuple(broken), small.action, small.concept, small.effect, small.rate_hz,
                                           small.seed, small.joints), tmp_path / "bag", tmp_path / "ranges.csv")
    t = (len(small.sequences[0]) + 2) / small.rate_hz + 1.0  # after the first demonstration and its gap
    assert _error(bag, labels) == (f"{bag}:t={t:.3f}s: joint(s) ['RShoulderPitch'] are NaN or inf; cut the range "
                                   "around the frames without a position")


def _labels(path: Path, *rows: str) -> Path:
    path.write_text("start,end,effect\n" + "".join(f"{row}\n" for row in rows))
    return path


def test_a_range_without_messages_is_named(small, tmp_path):
    bag, _ = write_rosbag(small, tmp_path / "bag", tmp_path / "ranges.csv")
    labels = _labels(tmp_path / "l.csv", "0.0,1.0,angry", "500,501,happy")
    assert _error(bag, labels) == (f"{labels}:3: no /joint_states message in t=500.000s..t=501.000s; correct the "
                                   "range, or delete the line")


@pytest.mark.parametrize(("rows", "line", "problem"), [
    (("0.0,2.0,angry", "1.5,3.0,happy"), 3, "its range overlaps line 2's; make the ranges disjoint"),
    (("1.5,3.0,happy", "0.0,2.0,angry"), 2, "its range overlaps line 3's"),
    (("2.0,1.0,angry",), 2, "range 2-1 s ends before it starts"),
    (("0.0,1.0,",), 2, "no effect; write the effect"),
    (("0.0,one,angry",), 2, "column end: 'one' is not a number"),
    (("0.0,1.0,angry", f"{BAG_START_NS / 1e9 + 5},{BAG_START_NS / 1e9 + 6},happy"), 3,
     "mixes Unix times (line 3) with times from the bag's first message (line 2)"),
])
def test_bad_ranges_are_named_with_their_line(small, tmp_path, rows, line, problem):
    bag, _ = write_rosbag(small, tmp_path / "bag", tmp_path / "ranges.csv")
    labels = _labels(tmp_path / "l.csv", *rows)
    assert _error(bag, labels).startswith(f"{labels}:{line}: {problem}")


def test_adjacent_ranges_do_not_overlap(small, tmp_path):
    bag, _ = write_rosbag(small, tmp_path / "bag", tmp_path / "ranges.csv")
    read = read_dataset(bag, labels=_labels(tmp_path / "l.csv", "0.0,1.0,angry", "1.0,2.0,happy"))
    assert len(read) == 2 and read.effect == ("angry", "happy")


def test_a_missing_topic_or_labels_is_named(small, tmp_path):
    bag, labels = write_rosbag(small, tmp_path / "bag", tmp_path / "ranges.csv")
    assert _error(bag, labels, topic="/arm/joints") == (
        f"{bag}: no topic /arm/joints in the bag (it has ['/joint_states (sensor_msgs/msg/JointState)']); name the "
        "JointState topic (--topic)")
    with pytest.raises(DatasetError, match=r"bag: a bag needs its labels.*; pass a labels CSV \(--labels\)"):
        read_dataset(bag)


def test_an_mcap_that_is_not_a_bag_is_named(tmp_path):
    path = tmp_path / "bus.mcap"
    path.write_bytes(b"not an mcap file")
    assert _error(path, _labels(tmp_path / "l.csv", "0,1,angry")).startswith(
        f"{path}: cannot read it as a ROS 2 bag (")
