"""cil.runtime.ros2 against zenoh-ros2-sdk, an independent pure-Python rmw_zenoh client (ROBOTIS).

The sdk computes type hashes with its own code (not rosbags' ``hash_rihs01``) and writes its own
keys, attachments and tokens, so agreeing with it checks our wire format against a second reading of
rmw_zenoh's design document: its subscriber decodes our ``/joint_angles``, our subscription decodes
its ``/joint_states``, and the liveliness tokens of both sides are listed as ``names`` writes them.
The sdk reads its .msg files from a local folder (sim/ros2_msgs and the package's own
naoqi_bridge_msgs), never from the network. Everything runs on loopback through a test router,
multicast scouting off.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from zenoh_ros2_sdk import ROS2Publisher, ROS2Subscriber

from cil.runtime.agent import open_session
from cil.runtime.ros2.endpoints import Fault, Received, Ros2Node, graph_tokens
from cil.runtime.ros2.interfaces import Interfaces
from cil.runtime.ros2.names import NodeIdentity, Qos, endpoint_token, node_token
from cil.testing import Router, eventually

pytestmark = [pytest.mark.integration]

REPO = Path(__file__).resolve().parents[1]
JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_ANGLES = "naoqi_bridge_msgs/msg/JointAnglesWithSpeed"
ARM = ["RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll"]


@pytest.fixture(scope="module")
def jazzy() -> Interfaces:
    return Interfaces("jazzy")


@pytest.fixture
def ours(cil_router: Router):
    s = open_session(cil_router.settings())
    try:
        yield s
    finally:
        s.close()


def test_the_sdk_does_not_shadow_the_projects_packages() -> None:
    """The sdk installs top-level ``messages`` and ``scripts``; the project's are ``cil.*``."""
    import cil.messages.body

    assert Path(cil.messages.body.__file__).resolve().is_relative_to(REPO)


async def test_the_sdk_decodes_our_joint_angles(sdk_port: int, ours, jazzy: Interfaces) -> None:
    got: list[object] = []
    sdk_sub = ROS2Subscriber("/joint_angles", JOINT_ANGLES, got.append, node_name="naoqi_driver",
                             router_port=sdk_port)
    try:
        with Ros2Node(ours, jazzy, "cil_body") as body:
            pub = body.publisher("/joint_angles", JOINT_ANGLES)
            assert pub.key == sdk_sub.keyexpr  # the sdk's own hash of the .msg equals rosbags'
            await eventually(lambda: pub._publisher.matching_status.matching, what="the sdk's subscriber")
            header = jazzy.new("std_msgs/msg/Header", stamp=jazzy.new("builtin_interfaces/msg/Time", sec=4,
                                                                       nanosec=500), frame_id="")
            pub.publish(jazzy.new(JOINT_ANGLES, header=header, joint_names=ARM,
                                  joint_angles=np.array([0.5, -0.25, 1.0, 0.75], dtype=np.float32), speed=0.2,
                                  relative=0))
            await eventually(lambda: got, what="the sdk's callback")
    finally:
        sdk_sub.close()
    message = got[0]
    assert message.joint_names == ARM
    assert message.joint_angles.tolist() == [0.5, -0.25, 1.0, 0.75]
    assert message.speed == pytest.approx(0.2) and message.relative == 0
    assert (message.header.stamp.sec, message.header.stamp.nanosec) == (4, 500)


async def test_we_decode_the_sdks_joint_states(sdk_port: int, ours, jazzy: Interfaces) -> None:
    sdk_pub = ROS2Publisher("/joint_states", JOINT_STATE, node_name="naoqi_driver", router_port=sdk_port)
    types = sdk_pub.session_mgr.store.types
    messages: list[Received] = []
    faults: list[Fault] = []
    try:
        with Ros2Node(ours, jazzy, "cil_body") as body:
            sub = body.subscription("/joint_states", JOINT_STATE, messages.append, faults.append)
            assert sub.key == sdk_pub.keyexpr == (
                "0/joint_states/sensor_msgs::msg::dds_::JointState_/"
                "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e")
            await eventually(lambda: sdk_pub.pub.matching_status.matching, what="our subscription")
            for k in range(2):
                header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=10 + k,
                                                                                                  nanosec=0),
                                                      frame_id="base_link")
                sdk_pub.publish(header=header, name=ARM, position=np.array([0.1, -0.2, 0.3, 0.4 + k]),
                                velocity=np.array([], dtype=np.float64), effort=np.array([], dtype=np.float64))
            await eventually(lambda: len(messages) == 2, what="two joint states")
    finally:
        sdk_pub.close()
    assert faults == []
    assert [m.message.name for m in messages] == [ARM, ARM]
    assert [m.message.position.tolist() for m in messages] == [[0.1, -0.2, 0.3, 0.4], [0.1, -0.2, 0.3, 1.4]]
    assert [m.message.header.stamp.sec for m in messages] == [10, 11]
    assert [m.attachment.gid for m in messages] == [sdk_pub.publisher_gid] * 2
    assert messages[1].attachment.sequence == messages[0].attachment.sequence + 1


async def test_both_sides_tokens_are_listed_as_the_design_gives_them(sdk_port: int, ours, jazzy: Interfaces) -> None:
    sdk_pub = ROS2Publisher("/joint_states", JOINT_STATE, node_name="naoqi_driver", router_port=sdk_port)
    sdk_sub = ROS2Subscriber("/joint_angles", JOINT_ANGLES, lambda _: None, node_name="naoqi_driver_sub",
                             router_port=sdk_port)
    sdk_session = sdk_pub.session_mgr.session
    try:
        with Ros2Node(ours, jazzy, "cil_body") as body:
            pub = body.publisher("/joint_angles", JOINT_ANGLES)
            sub = body.subscription("/joint_states", JOINT_STATE, lambda _: None, lambda _: None)
            theirs = []
            for endpoint, kind, topic, typename in ((sdk_pub, "MP", "/joint_states", JOINT_STATE),
                                                    (sdk_sub, "MS", "/joint_angles", JOINT_ANGLES)):
                node = NodeIdentity(domain=0, zid=sdk_pub.session_mgr.session_id, node_id=endpoint.node_id,
                                    name=endpoint.node_name)
                theirs += [node_token(node), endpoint_token(node, endpoint.entity_id, kind, topic, typename,
                                                            jazzy.type_hash(typename), Qos())]
            mine = [node_token(body.identity), pub.token_key, sub.token_key]
            zid = body.identity.zid
            assert mine == [
                f"@ros2_lv/0/{zid}/0/0/NN/%/%/cil_body",
                (f"@ros2_lv/0/{zid}/0/1/MP/%/%/cil_body/%joint_angles/"
                 f"naoqi_bridge_msgs::msg::dds_::JointAnglesWithSpeed_/{jazzy.type_hash(JOINT_ANGLES)}/::,10:,:,:,,"),
                (f"@ros2_lv/0/{zid}/0/2/MS/%/%/cil_body/%joint_states/"
                 f"sensor_msgs::msg::dds_::JointState_/{jazzy.type_hash(JOINT_STATE)}/::,10:,:,:,,"),
            ]
            # what our side lists is exactly both sides' tokens, the sdk's written by our functions
            await eventually(lambda: graph_tokens(ours, domain=0, timeout_s=0.5) == sorted(mine + theirs),
                             what="both sides' tokens, from our session")
            # and the sdk's session lists ours (once the router has told it: one get right after our
            # side's listing missed them about once in ten runs here)
            def sdk_lists() -> set[str]:
                replies = sdk_session.liveliness().get("@ros2_lv/**", timeout=0.5)
                return {str(r.ok.key_expr) for r in replies if r.ok is not None}

            await eventually(lambda: set(mine) <= sdk_lists(), what="our tokens, from the sdk's session")
    finally:
        sdk_sub.close()
        sdk_pub.close()
