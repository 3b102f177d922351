"""rmw_zenoh's wire format as cil.runtime.ros2 writes it, held to the forms in ../shared/NOTES.md
(taken from ros2/rmw_zenoh's docs/design.md and checked there against zenoh-ros2-sdk's samples)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cil.runtime.ros2.attachment import ATTACHMENT_SIZE, Attachment, AttachmentError, decode_attachment
from cil.runtime.ros2.interfaces import CdrError, Interfaces
from cil.runtime.ros2.names import (
    Durability,
    NodeIdentity,
    Qos,
    Reliability,
    dds_type_name,
    endpoint_token,
    fully_qualified,
    node_token,
    parse_token,
    topic_key,
)

JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_ANGLES = "naoqi_bridge_msgs/msg/JointAnglesWithSpeed"
HEAD_TOUCH = "naoqi_bridge_msgs/msg/HeadTouch"
#: NOTES.md: the hash zenoh-ros2-sdk's JointState publisher put in its key (Jazzy and later)
JOINT_STATE_HASH = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
ZID = "1f2e3d4c5b6a79880123456789abcdef"


@pytest.fixture(scope="module")
def jazzy() -> Interfaces:
    return Interfaces("jazzy")


def test_joint_state_hash_is_the_one_ros2_uses(jazzy: Interfaces) -> None:
    assert jazzy.type_hash(JOINT_STATE) == JOINT_STATE_HASH


def test_humble_writes_no_hash() -> None:
    assert Interfaces("humble").type_hash(JOINT_STATE) == "TypeHashNotSupported"


def test_unknown_distribution_and_type_are_refused(jazzy: Interfaces) -> None:
    with pytest.raises(ValueError, match="Unknown ROS 2 distribution 'foxy'"):
        Interfaces("foxy")
    with pytest.raises(KeyError, match="naoqi_bridge_msgs/msg/Nope"):
        jazzy.type_hash("naoqi_bridge_msgs/msg/Nope")


def test_joint_states_key_is_notes_example(jazzy: Interfaces) -> None:
    key = topic_key(0, "/joint_states", JOINT_STATE, jazzy.type_hash(JOINT_STATE))
    assert key == f"0/joint_states/sensor_msgs::msg::dds_::JointState_/{JOINT_STATE_HASH}"


def test_humble_key_form() -> None:
    key = topic_key(0, "/joint_states", JOINT_STATE, Interfaces("humble").type_hash(JOINT_STATE))
    assert key == "0/joint_states/sensor_msgs::msg::dds_::JointState_/TypeHashNotSupported"


@pytest.mark.parametrize(("topic", "namespace", "expected"), [
    ("joint_states", "/nao", "/nao/joint_states"),
    ("joint_states", "nao/", "/nao/joint_states"),
    ("camera/front/image_raw", "/robots/nao", "/robots/nao/camera/front/image_raw"),
    ("/joint_states", "/nao", "/joint_states"),  # an absolute name ignores the namespace
    ("joint_states", "/", "/joint_states"),
    ("joint_states", "", "/joint_states"),
])
def test_names_resolve_in_the_namespace(topic: str, namespace: str, expected: str) -> None:
    assert fully_qualified(topic, namespace) == expected


def test_namespaced_key_and_domain(jazzy: Interfaces) -> None:
    key = topic_key(7, "joint_angles", JOINT_ANGLES, jazzy.type_hash(JOINT_ANGLES), namespace="/nao")
    assert key == f"7/nao/joint_angles/naoqi_bridge_msgs::msg::dds_::JointAnglesWithSpeed_/{jazzy.type_hash(JOINT_ANGLES)}"


@pytest.mark.parametrize(("call", "match"), [
    (lambda: fully_qualified("~/private"), "not a ROS 2 name"),
    (lambda: fully_qualified("joint//states"), "not a ROS 2 name"),
    (lambda: fully_qualified("x", "/a b"), "not a ROS 2 namespace"),
    (lambda: dds_type_name("sensor_msgs/JointState"), "not of the form"),
    (lambda: topic_key(233, "/x", JOINT_STATE, JOINT_STATE_HASH), "outside 0..232"),
    (lambda: topic_key(0, "/x", JOINT_STATE, "RIHS01_abc"), "neither RIHS01"),
])
def test_bad_names_are_refused(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()


def test_shipped_naoqi_types_have_hashes_and_constants(jazzy: Interfaces) -> None:
    """The .msg files rosbags lacks are registered; their hashes are RIHS01 and differ from each other."""
    hashes = {jazzy.type_hash(t) for t in (JOINT_ANGLES, HEAD_TOUCH)}
    assert len(hashes) == 2 and all(h.startswith("RIHS01_") and len(h) == 7 + 64 for h in hashes)
    touch = jazzy.new(HEAD_TOUCH, button=3, state=1)
    assert (touch.BUTTON_REAR, touch.STATE_PRESSED) == (3, 1)


def joint_angles(interfaces: Interfaces) -> object:
    header = interfaces.new("std_msgs/msg/Header", stamp=interfaces.new("builtin_interfaces/msg/Time", sec=12,
                                                                         nanosec=5), frame_id="")
    return interfaces.new(JOINT_ANGLES, header=header, joint_names=["RShoulderPitch", "RElbowRoll"],
                          joint_angles=np.array([0.5, 1.25], dtype=np.float32), speed=0.1, relative=0)


def test_cdr_round_trip_with_the_little_endian_header(jazzy: Interfaces) -> None:
    raw = jazzy.encode(joint_angles(jazzy), JOINT_ANGLES)
    assert raw[:4] == b"\x00\x01\x00\x00"
    back = jazzy.decode(raw, JOINT_ANGLES)
    assert back.joint_names == ["RShoulderPitch", "RElbowRoll"]
    assert back.joint_angles.tolist() == [0.5, 1.25]
    assert math.isclose(back.speed, 0.1, rel_tol=1e-6) and back.header.stamp.sec == 12


@pytest.mark.parametrize("cut", [0, 3, 10, -5])
def test_truncated_cdr_is_refused(jazzy: Interfaces, cut: int) -> None:
    raw = jazzy.encode(joint_angles(jazzy), JOINT_ANGLES)
    with pytest.raises(CdrError, match="not a CDR naoqi_bridge_msgs/msg/JointAnglesWithSpeed"):
        jazzy.decode(raw[:cut], JOINT_ANGLES)


def test_garbage_cdr_is_refused(jazzy: Interfaces) -> None:
    with pytest.raises(CdrError, match="not a CDR sensor_msgs/msg/JointState"):
        jazzy.decode(b"\x00\x01\x00\x00" + b"\xff" * 40, JOINT_STATE)


def test_attachment_round_trip() -> None:
    gid = bytes(range(16))
    raw = Attachment(sequence=41, timestamp_ns=1_766_000_000_123_456_789, gid=gid).encode()
    assert len(raw) == ATTACHMENT_SIZE == 33
    assert raw[:8] == (41).to_bytes(8, "little") and raw[16] == 16 and raw[17:] == gid
    assert decode_attachment(raw) == Attachment(41, 1_766_000_000_123_456_789, gid)


@pytest.mark.parametrize(("raw", "match"), [
    (None, "has no attachment"),
    (b"\x00" * 32, "32 bytes, not rmw_zenoh's 33"),
    (b"\x00" * 34, "34 bytes"),
    (b"\x00" * 16 + b"\x08" + b"\x00" * 16, "GID length byte is 8"),
])
def test_bad_attachment_is_refused(raw: bytes | None, match: str) -> None:
    with pytest.raises(AttachmentError, match=match):
        decode_attachment(raw)


def test_tokens_are_notes_examples(jazzy: Interfaces) -> None:
    node = NodeIdentity(domain=0, zid=ZID, node_id=0, name="talker")
    assert node_token(node) == f"@ros2_lv/0/{ZID}/0/0/NN/%/%/talker"
    token = endpoint_token(node, 0, "MP", "/joint_states", JOINT_STATE, jazzy.type_hash(JOINT_STATE), Qos())
    assert token == (f"@ros2_lv/0/{ZID}/0/0/MP/%/%/talker/%joint_states/"
                     f"sensor_msgs::msg::dds_::JointState_/{JOINT_STATE_HASH}/::,10:,:,:,,")


def test_namespaced_subscription_token_reads_back(jazzy: Interfaces) -> None:
    node = NodeIdentity(domain=3, zid=ZID, node_id=1, name="cil_body", namespace="nao/", enclave="/sros")
    token = endpoint_token(node, 4, "MS", "joint_angles", JOINT_ANGLES, jazzy.type_hash(JOINT_ANGLES),
                           Qos(depth=1, durability=Durability.TRANSIENT_LOCAL))
    assert token.startswith(f"@ros2_lv/3/{ZID}/1/4/MS/%sros/%nao/cil_body/%nao%joint_angles/")
    entity = parse_token(token)
    assert (entity.kind, entity.namespace, entity.enclave, entity.topic) == ("MS", "/nao", "/sros", "/nao/joint_angles")
    assert (entity.dds_type, entity.qos) == ("naoqi_bridge_msgs::msg::dds_::JointAnglesWithSpeed_", ":1:,1:,:,:,,")
    assert parse_token(node_token(node)).kind == "NN"
    with pytest.raises(ValueError, match="neither a node token"):
        parse_token(f"@ros2_lv/0/{ZID}/0/0/XX/%/%/talker")


@pytest.mark.parametrize(("qos", "field"), [
    (Qos(), "::,10:,:,:,,"),
    (Qos(durability=Durability.TRANSIENT_LOCAL, depth=1), ":1:,1:,:,:,,"),
    (Qos(reliability=Reliability.BEST_EFFORT, depth=5), "2::,5:,:,:,,"),
])
def test_qos_fields_are_notes_examples(qos: Qos, field: str) -> None:
    assert qos.token_field() == field
