"""cil.runtime.ros2's node, publisher and subscription over real Zenoh sessions on loopback.

Two peer sessions linked through a test router (multicast scouting off, free port): what one node
publishes the other decodes, with rmw_zenoh's attachment; what a foreign sender puts wrong (no
attachment, a short one, truncated or corrupt CDR) is reported as a fault and the subscription
keeps serving; the tokens the nodes declare are what the graph lists, and go with the node.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
import zenoh

from cil.runtime.agent import open_session
from cil.runtime.ros2.attachment import Attachment
from cil.runtime.ros2.endpoints import Fault, Received, Ros2Node, graph_tokens
from cil.runtime.ros2.interfaces import Interfaces
from cil.runtime.ros2.names import Qos, Reliability, endpoint_token, node_token
from cil.testing import Router, eventually

pytestmark = [pytest.mark.integration]

JOINT_STATE = "sensor_msgs/msg/JointState"


@pytest.fixture(scope="module")
def jazzy() -> Interfaces:
    return Interfaces("jazzy")


@pytest.fixture
def sessions(cil_router: Router) -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    a, b = open_session(cil_router.settings()), open_session(cil_router.settings())
    try:
        yield a, b
    finally:
        a.close()
        b.close()


def joint_state(interfaces: Interfaces, positions: list[float]) -> object:
    header = interfaces.new("std_msgs/msg/Header", stamp=interfaces.new("builtin_interfaces/msg/Time", sec=3,
                                                                         nanosec=0), frame_id="")
    names = ["RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll"][: len(positions)]
    empty = np.array([], dtype=np.float64)
    return interfaces.new(JOINT_STATE, header=header, name=names, position=np.array(positions), velocity=empty,
                          effort=empty)


class Taken:
    """What a subscription handed over, in order."""

    def __init__(self) -> None:
        self.messages: list[Received] = []
        self.faults: list[Fault] = []


async def matched(publisher) -> None:
    await eventually(lambda: publisher._publisher.matching_status.matching, what="the subscription to be matched")


async def test_what_one_node_publishes_the_other_decodes(sessions, jazzy: Interfaces) -> None:
    a, b = sessions
    taken = Taken()
    with Ros2Node(a, jazzy, "robot") as robot, Ros2Node(b, jazzy, "cil_body") as body:
        sub = body.subscription("/joint_states", JOINT_STATE, taken.messages.append, taken.faults.append)
        pub = robot.publisher("/joint_states", JOINT_STATE)
        assert pub.key == sub.key == ("0/joint_states/sensor_msgs::msg::dds_::JointState_/"
                                      "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e")
        await matched(pub)
        sent = [pub.publish(joint_state(jazzy, [0.1 * k, -0.2, 0.3, 0.4])) for k in range(3)]
        await eventually(lambda: len(taken.messages) == 3, what="three joint states")
    assert taken.faults == []
    assert [m.attachment for m in taken.messages] == sent
    assert [m.attachment.sequence for m in taken.messages] == [1, 2, 3]
    assert {m.attachment.gid for m in taken.messages} == {pub.gid}
    assert [m.message.position.tolist()[0] for m in taken.messages] == pytest.approx([0.0, 0.1, 0.2])
    assert taken.messages[0].message.name == ["RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll"]


async def test_bad_samples_are_reported_and_the_subscription_keeps_serving(sessions, jazzy: Interfaces) -> None:
    a, b = sessions
    taken = Taken()
    with Ros2Node(b, jazzy, "cil_body") as body, Ros2Node(a, jazzy, "robot") as robot:
        sub = body.subscription("/joint_states", JOINT_STATE, taken.messages.append, taken.faults.append)
        good = jazzy.encode(joint_state(jazzy, [0.5, -0.5, 0.0, 1.0]), JOINT_STATE)
        attachment = Attachment(7, 1, bytes(16)).encode()
        foreign = a.declare_publisher(sub.key)
        await eventually(lambda: foreign.matching_status.matching, what="the subscription to be matched")
        foreign.put(good)  # no attachment: a ROS 2 subscriber drops this
        foreign.put(good, attachment=attachment[:20])
        foreign.put(good[: len(good) // 2], attachment=attachment)
        foreign.put(b"\x00\x01\x00\x00" + b"\xff" * 24, attachment=attachment)
        foreign.undeclare()
        pub = robot.publisher("/joint_states", JOINT_STATE)
        await matched(pub)
        pub.publish(joint_state(jazzy, [0.5, -0.5, 0.0, 1.0]))
        await eventually(lambda: len(taken.messages) == 1 and len(taken.faults) == 4, what="four faults, one message")
    assert [(f.kind, f.key) for f in taken.faults] == [(kind, sub.key) for kind in
                                                       ("attachment", "attachment", "payload", "payload")]
    assert "has no attachment" in taken.faults[0].detail and "20 bytes" in taken.faults[1].detail
    assert [f.payload_size for f in taken.faults] == [len(good), len(good), len(good) // 2, 28]
    assert taken.messages[0].message.position.tolist() == [0.5, -0.5, 0.0, 1.0]


async def test_a_failing_handler_is_reported_and_the_next_sample_delivered(sessions, jazzy: Interfaces) -> None:
    a, b = sessions
    taken = Taken()

    def handler(received: Received) -> None:
        if received.attachment.sequence == 1:
            raise RuntimeError("first one fails")
        taken.messages.append(received)

    with Ros2Node(a, jazzy, "robot") as robot, Ros2Node(b, jazzy, "cil_body") as body:
        body.subscription("/joint_states", JOINT_STATE, handler, taken.faults.append)
        pub = robot.publisher("/joint_states", JOINT_STATE)
        await matched(pub)
        pub.publish(joint_state(jazzy, [0.0]))
        pub.publish(joint_state(jazzy, [1.0]))
        await eventually(lambda: taken.messages and taken.faults, what="a fault and a message")
    assert [(f.kind, f.detail) for f in taken.faults] == [("handler", "RuntimeError: first one fails")]
    assert [m.attachment.sequence for m in taken.messages] == [2]


async def test_callbacks_run_on_the_given_loop(sessions, jazzy: Interfaces) -> None:
    a, b = sessions
    threads: list[int] = []
    with Ros2Node(a, jazzy, "robot") as robot, Ros2Node(b, jazzy, "cil_body") as body:
        body.subscription("/joint_states", JOINT_STATE, lambda _: threads.append(threading.get_ident()),
                          lambda _: None, loop=asyncio.get_running_loop())
        pub = robot.publisher("/joint_states", JOINT_STATE)
        await matched(pub)
        pub.publish(joint_state(jazzy, [0.0]))
        await eventually(lambda: threads, what="a message")
    assert threads == [threading.get_ident()]


async def test_humble_and_jazzy_topics_do_not_meet(sessions, jazzy: Interfaces) -> None:
    """The hash slot separates them: a Humble subscriber takes a Humble publisher's samples only."""
    a, b = sessions
    humble = Interfaces("humble")
    on_jazzy, on_humble = Taken(), Taken()
    with (Ros2Node(a, humble, "robot") as robot, Ros2Node(b, jazzy, "jazzy_body") as jazzy_body,
          Ros2Node(b, humble, "humble_body", node_id=10) as humble_body):
        jazzy_body.subscription("/joint_states", JOINT_STATE, on_jazzy.messages.append, on_jazzy.faults.append)
        humble_body.subscription("/joint_states", JOINT_STATE, on_humble.messages.append, on_humble.faults.append)
        pub = robot.publisher("/joint_states", JOINT_STATE)
        assert pub.key.endswith("/TypeHashNotSupported")
        await matched(pub)
        pub.publish(joint_state(humble, [0.25]))
        await eventually(lambda: on_humble.messages, what="the Humble subscriber's message")
        await asyncio.sleep(0.2)
    assert on_jazzy.messages == [] and on_jazzy.faults == []
    assert on_humble.messages[0].message.position.tolist() == [0.25]


async def test_the_graph_lists_the_nodes_tokens_until_they_close(sessions, jazzy: Interfaces) -> None:
    a, b = sessions
    robot = Ros2Node(a, jazzy, "robot", namespace="/nao", domain=5)
    pub = robot.publisher("joint_states", JOINT_STATE, Qos(reliability=Reliability.BEST_EFFORT, depth=5))
    sub = robot.subscription("joint_angles", "naoqi_bridge_msgs/msg/JointAnglesWithSpeed", lambda _: None,
                             lambda _: None)
    zid = str(a.info.zid())
    angles_hash = jazzy.type_hash("naoqi_bridge_msgs/msg/JointAnglesWithSpeed")
    expected = sorted([
        f"@ros2_lv/5/{zid}/0/0/NN/%/%nao/robot",
        (f"@ros2_lv/5/{zid}/0/1/MP/%/%nao/robot/%nao%joint_states/sensor_msgs::msg::dds_::JointState_/"
         f"{jazzy.type_hash(JOINT_STATE)}/2::,5:,:,:,,"),
        (f"@ros2_lv/5/{zid}/0/2/MS/%/%nao/robot/%nao%joint_angles/"
         f"naoqi_bridge_msgs::msg::dds_::JointAnglesWithSpeed_/{angles_hash}/::,10:,:,:,,"),
    ])
    assert sorted([node_token(robot.identity), pub.token_key, sub.token_key]) == expected
    assert pub.token_key == endpoint_token(robot.identity, 1, "MP", "joint_states", JOINT_STATE,
                                           jazzy.type_hash(JOINT_STATE), Qos(reliability=Reliability.BEST_EFFORT,
                                                                             depth=5))
    await eventually(lambda: graph_tokens(b, domain=5, timeout_s=0.5) == expected, what="the three tokens")
    assert graph_tokens(b, domain=0, timeout_s=0.5) == []
    robot.close()
    await eventually(lambda: graph_tokens(b, domain=5, timeout_s=0.5) == [], what="the tokens to go")


async def test_a_busy_loop_keeps_the_newest_samples_its_qos_depth_allows(sessions, jazzy: Interfaces) -> None:
    """KEEP_LAST 2 on a loop that is busy while ten samples come: the two newest are delivered, in
    order, and eight are counted dropped (what a ROS 2 subscription with that QoS would keep)."""
    a, b = sessions
    taken = Taken()
    with Ros2Node(a, jazzy, "robot") as robot, Ros2Node(b, jazzy, "cil_body") as body:
        sub = body.subscription("/joint_states", JOINT_STATE, taken.messages.append, taken.faults.append,
                                qos=Qos(depth=2), loop=asyncio.get_running_loop())
        pub = robot.publisher("/joint_states", JOINT_STATE)
        await matched(pub)
        for k in range(10):
            pub.publish(joint_state(jazzy, [float(k)]))
        time.sleep(0.5)  # noqa: ASYNC251  (the point: the loop is busy while Zenoh's thread hands them over)
        await eventually(lambda: len(taken.messages) == 2, what="the two newest")
        await asyncio.sleep(0.1)
    assert [m.message.position.tolist() for m in taken.messages] == [[8.0], [9.0]]
    assert sub.dropped == 8 and taken.faults == []
