"""The ROS 2 body agent live, with zenoh-ros2-sdk standing in for the NAO's driver (naoqi_driver2).

The sdk is an independent rmw_zenoh client, so what the agent takes and sends is checked against
a second reading of the wire format, not against our own code: its ``/joint_states`` become the
body's right-arm joint states, what it sends wrong is reported on the agent's error key while the
agent keeps serving, and the body's joint trajectories reach it as clamped ``/joint_angles``.
Real Zenoh sessions on loopback through the test's router, multicast scouting off.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator

import numpy as np
import pytest
from zenoh_ros2_sdk import ROS2Publisher, ROS2Subscriber

from cil.agents.ros2_body.agent import Ros2BodyAgent
from cil.messages import JointTrajectoryCommand, Keys, SayRequest, StopRequest, TeachingSession
from cil.runtime.ros2.attachment import Attachment
from cil.runtime.ros2.names import parse_token
from cil.runtime.schemas import RuntimeKeys
from cil.runtime.wire import NDArray
from cil.sim.nao_model import RIGHT_ARM_LIMITS
from cil.testing import Agents, Router, eventually
from tests.support.agents import Commander

pytestmark = [pytest.mark.integration]

JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_ANGLES = "naoqi_bridge_msgs/msg/JointAnglesWithSpeed"
ARM = ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll")
#: a whole robot's joints in the driver's order, the arm's among them
ROBOT = ("HeadYaw", "HeadPitch", "LShoulderPitch", "RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll",
         "RWristYaw")


def publish_state(driver: ROS2Publisher, names: tuple[str, ...], positions: list[float], sec: int) -> None:
    types = driver.session_mgr.store.types
    header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=250_000_000),
                                          frame_id="")
    empty = np.array([], dtype=np.float64)
    driver.publish(header=header, name=list(names), position=np.array(positions), velocity=empty, effort=empty)


@contextlib.asynccontextmanager
async def driver_both_ways(sdk_port: int, received: list[object]) -> AsyncIterator[ROS2Publisher]:
    """The robot's driver both ways: its /joint_angles subscriber appending to ``received``, and
    its /joint_states publisher (yielded), closed after."""
    driver = await asyncio.to_thread(ROS2Subscriber, "/joint_angles", JOINT_ANGLES, received.append,
                                     node_name="naoqi_driver", router_port=sdk_port)
    joints = await asyncio.to_thread(ROS2Publisher, "/joint_states", JOINT_STATE, node_name="naoqi_driver_js",
                                     router_port=sdk_port)
    try:
        yield joints
    finally:
        joints.close()
        driver.close()


async def test_the_robots_joint_states_become_the_bodys_and_bad_ones_are_reported(agents: Agents,
                                                                                  sdk_port: int) -> None:
    states = agents.client.subscribe(Keys.JOINT_STATES)
    errors = agents.client.subscribe(RuntimeKeys.ERRORS)
    await agents.start(Ros2BodyAgent, "body")
    # the sdk opens its session as it makes its first endpoint: off the loop the agent serves on
    driver = await asyncio.to_thread(ROS2Publisher, "/joint_states", JOINT_STATE, node_name="naoqi_driver",
                                     router_port=sdk_port)
    try:
        await eventually(lambda: driver.pub.matching_status.matching, what="the body's subscription")
        publish_state(driver, ROBOT, [0.0, 0.1, 0.2, 0.5, -0.3, 1.2, 0.8, 0.0], sec=100)
        first = await states.next()
        assert (first.names, first.positions, first.seq) == (ARM, (0.5, -0.3, 1.2, 0.8), 0)
        assert first.stamp == pytest.approx(100.25)

        publish_state(driver, ROBOT[:-2], [0.0] * 6, sec=101)  # no RElbowRoll
        await errors.until(lambda e: "lacks RElbowRoll" in e.error, what="the missing joint reported")
        publish_state(driver, ROBOT, [0.0, 0.0, 0.0, math.nan, 0.0, 0.0, 0.5, 0.0], sec=102)
        await errors.until(lambda e: "RShoulderPitch=nan" in e.error, what="the NaN reported")
        good = bytes(driver.session_mgr.store.serialize_cdr(
            driver.msg_class(header=driver.session_mgr.store.types["std_msgs/msg/Header"](
                stamp=driver.session_mgr.store.types["builtin_interfaces/msg/Time"](sec=103, nanosec=0),
                frame_id=""), name=list(ARM), position=np.zeros(4), velocity=np.zeros(0), effort=np.zeros(0)),
            JOINT_STATE))
        driver.session_mgr.session.put(driver.keyexpr, good)  # without the attachment
        await errors.until(lambda e: e.error.startswith("attachment: the sample has no attachment"),
                           what="the missing attachment reported")
        driver.session_mgr.session.put(driver.keyexpr, good[:17], attachment=Attachment(1, 0, bytes(16)).encode())
        await errors.until(lambda e: e.error.startswith("payload: payload of 17 bytes is not a CDR"),
                           what="the truncated payload reported")

        publish_state(driver, ROBOT, [0.0, 0.0, 0.0, 0.4, -0.2, 1.0, 0.6, 0.0], sec=104)
        after = await states.next()
        assert (after.positions, after.seq) == ((0.4, -0.2, 1.0, 0.6), 1)  # the bad ones published nothing
        assert {e.agent for e in errors.messages} == {"body"}
        assert all(e.key == driver.keyexpr for e in errors.messages)
    finally:
        driver.close()


async def test_the_bodys_trajectories_reach_the_robot_clamped_and_capped(agents: Agents, sdk_port: int) -> None:
    received: list[object] = []
    driver = await asyncio.to_thread(ROS2Subscriber, "/joint_angles", JOINT_ANGLES, received.append,
                                     node_name="naoqi_driver", router_port=sdk_port)
    motion = agents.client.subscribe(Keys.MOTION)
    errors = agents.client.subscribe(RuntimeKeys.ERRORS)
    try:
        body = await agents.start(Ros2BodyAgent, "body", {"max_speed": 0.25, "min_speed": 0.05})
        await eventually(lambda: body.angles._publisher.matching_status.matching, what="the driver's subscription")
        await agents.client.subscribed(Keys.JOINT_TRAJECTORY)
        agents.client.publish(Keys.JOINT_TRAJECTORY, JointTrajectoryCommand(
            command_id="bad", rate_hz=20.0, names=("RShoulderPitch", "HeadYaw"),
            positions=NDArray.from_numpy(np.zeros((2, 2)))))
        rows = np.array([[0.5, -0.3, 1.0, 0.8], [0.5, -0.3, 1.0, 0.8], [3.0, 1.0, -3.0, 0.0]])
        agents.client.publish(Keys.JOINT_TRAJECTORY, JointTrajectoryCommand(
            command_id="c1", rate_hz=20.0, names=ARM, positions=NDArray.from_numpy(rows)))
        begin = await motion.next()
        end = await motion.next()
        await eventually(lambda: len(received) == 5, what="the way in, three joint targets and the last again")
    finally:
        driver.close()
    assert [(m.command_id, m.phase, m.kind) for m in (begin, end)] == [("c1", "begin", "commanded"),
                                                                       ("c1", "end", "commanded")]
    assert any("no joint limits for HeadYaw" in e.error for e in errors.messages)
    assert [list(m.joint_names) for m in received] == [list(ARM)] * 5
    limits = [RIGHT_ARM_LIMITS[n] for n in ARM]
    way_in, *rows_sent, last = received  # the arm brought to the first row at the cap, each row, the last at the cap
    assert last.joint_angles.tolist() == rows_sent[-1].joint_angles.tolist() and last.speed == pytest.approx(0.25)
    assert way_in.joint_angles.tolist() == rows_sent[0].joint_angles.tolist() == pytest.approx([0.5, -0.3, 1.0, 0.8])
    assert rows_sent[2].joint_angles.tolist() == pytest.approx(
        [limits[0].upper, limits[1].upper, limits[2].lower, limits[3].lower])
    assert [m.speed for m in received] == pytest.approx([0.25, 0.25, 0.05, 0.25, 0.25])
    assert {m.relative for m in received} == {0}


async def test_head_touches_become_tactile_events_on_the_robots_clock(agents: Agents, sdk_port: int) -> None:
    tactile = agents.client.subscribe(Keys.TACTILE)
    states = agents.client.subscribe(Keys.JOINT_STATES)
    errors = agents.client.subscribe(RuntimeKeys.ERRORS)
    await agents.start(Ros2BodyAgent, "body")
    driver = await asyncio.to_thread(ROS2Publisher, "/joint_states", JOINT_STATE, node_name="naoqi_driver",
                                     router_port=sdk_port)
    touch = await asyncio.to_thread(ROS2Publisher, "/head_touch", "naoqi_bridge_msgs/msg/HeadTouch",
                                    node_name="naoqi_driver_touch", router_port=sdk_port)
    try:
        await eventually(lambda: driver.pub.matching_status.matching and touch.pub.matching_status.matching,
                         what="the body's subscriptions")
        publish_state(driver, ROBOT, [0.0, 0.0, 0.0, 0.5, -0.3, 1.2, 0.8, 0.0], sec=500)  # the robot's clock
        await states.next()
        touch.publish(button=7, state=1)
        await errors.until(lambda e: "button 7 is none of" in e.error, what="the unknown button reported")
        touch.publish(button=3, state=1)
        touch.publish(button=3, state=0)
        pressed = await tactile.next()
        released = await tactile.next()
    finally:
        touch.close()
        driver.close()
    assert [(e.sensor, e.pressed) for e in (pressed, released)] == [("rear", True), ("rear", False)]
    assert 500.25 <= pressed.stamp <= released.stamp < 500.25 + 10  # the robot's time, not the wall clock


async def test_the_robots_camera_is_the_scene_view_thinned_to_its_rate(agents: Agents, sdk_port: int) -> None:
    views = agents.client.subscribe(Keys.SCENE_VIEW)
    errors = agents.client.subscribe(RuntimeKeys.ERRORS)
    await agents.start(Ros2BodyAgent, "body", {"view_rate_hz": 5.0, "view_width": 32, "view_height": 24})
    camera = await asyncio.to_thread(ROS2Publisher, "/camera/front/image_raw", "sensor_msgs/msg/Image",
                                     node_name="naoqi_driver", router_port=sdk_port)
    types = camera.session_mgr.store.types
    red = np.zeros((48, 64, 3), dtype=np.uint8)
    red[:, :, 0] = 255  # red in rgb8

    def frame(k: int, encoding: str = "rgb8") -> None:
        stamp = types["builtin_interfaces/msg/Time"](sec=20 + k // 30, nanosec=(k % 30) * 1_000_000_000 // 30)
        camera.publish(header=types["std_msgs/msg/Header"](stamp=stamp, frame_id="CameraTop_optical_frame"),
                       height=48, width=64, encoding=encoding, is_bigendian=0, step=64 * 3, data=red.reshape(-1))

    try:
        await eventually(lambda: camera.pub.matching_status.matching, what="the body's camera subscription")
        for k in range(30):  # one second of a 30 Hz camera
            frame(k)
            await asyncio.sleep(0.005)
        frame(45, encoding="yuv422")  # 21.5 s: due, but undecodable
        await errors.until(lambda e: "encoding 'yuv422'" in e.error, what="the unknown encoding reported")
        await eventually(lambda: len(views.messages) == 5, what="five views")
    finally:
        camera.close()
    assert [v.stamp for v in views.messages] == pytest.approx([20.0, 20.2, 20.4, 20.6, 20.8], abs=1e-6)
    first = views.messages[0]
    assert (first.image.width, first.image.height, first.source) == (32, 24, "ros2:/camera/front/image_raw")
    assert first.image.to_bgr()[0, 0].tolist() == [0, 0, 255]  # red, in BGR


async def test_a_humble_robot_is_met_on_the_unhashed_keys(agents: Agents, sdk_port: int) -> None:
    """Humble's rmw_zenoh writes TypeHashNotSupported where later ones write the RIHS01 hash: with
    distribution = humble the body subscribes there, and a Jazzy-keyed sample does not reach it."""
    states = agents.client.subscribe(Keys.JOINT_STATES)
    await agents.start(Ros2BodyAgent, "body", {"distribution": "humble"})
    humble = await asyncio.to_thread(ROS2Publisher, "/joint_states", JOINT_STATE, node_name="humble_driver",
                                     router_port=sdk_port, type_hash="TypeHashNotSupported")
    jazzy = await asyncio.to_thread(ROS2Publisher, "/joint_states", JOINT_STATE, node_name="jazzy_driver",
                                    router_port=sdk_port)
    try:
        assert humble.keyexpr == "0/joint_states/sensor_msgs::msg::dds_::JointState_/TypeHashNotSupported"
        await eventually(lambda: humble.pub.matching_status.matching, what="the body's Humble subscription")
        assert not jazzy.pub.matching_status.matching
        publish_state(jazzy, ROBOT, [0.0, 0.0, 0.0, 0.9, -0.9, 0.9, 0.9, 0.0], sec=1)
        publish_state(humble, ROBOT, [0.0, 0.0, 0.0, 0.1, -0.1, 0.1, 0.1, 0.0], sec=2)
        state = await states.next()
        await asyncio.sleep(0.2)
    finally:
        jazzy.close()
        humble.close()
    assert state.positions == (0.1, -0.1, 0.1, 0.1) and len(states.messages) == 1


async def test_a_motion_stops_with_the_arm_held_when_the_robot_goes_quiet(agents: Agents, sdk_port: int) -> None:
    received: list[object] = []
    motion = agents.client.subscribe(Keys.MOTION)
    errors = agents.client.subscribe(RuntimeKeys.ERRORS)
    states = agents.client.subscribe(Keys.JOINT_STATES)
    async with driver_both_ways(sdk_port, received) as joints:
        body = await agents.start(Ros2BodyAgent, "body", {"robot_quiet_s": 0.3})
        await eventually(lambda: body.angles._publisher.matching_status.matching and
                         joints.pub.matching_status.matching, what="both sides matched")
        await agents.client.subscribed(Keys.JOINT_TRAJECTORY)
        last_seen = [0.0, 0.0, 0.0, 0.4, -0.2, 0.6, 0.7, 0.0]
        publish_state(joints, ROBOT, last_seen, sec=30)  # heard once, then silent
        await states.next()
        rows = np.tile([0.5, -0.3, 1.0, 0.8], (40, 1))  # 2 s at 20 Hz
        agents.client.publish(Keys.JOINT_TRAJECTORY, JointTrajectoryCommand(
            command_id="long", rate_hz=20.0, names=ARM, positions=NDArray.from_numpy(rows)))
        begin = await motion.next()
        end = await motion.next(timeout=5.0)
        stopped = await errors.until(lambda e: "stopped after" in e.error, what="the stop reported")
        await eventually(lambda: received and received[-1].joint_angles.tolist() == pytest.approx(
            [0.4, -0.2, 0.6, 0.7]), what="the hold target")
    assert (begin.phase, end.phase, end.command_id) == ("begin", "end", "long")
    assert "command long stopped after" in stopped.error and "of 40 targets, arm held" in stopped.error
    assert len(received) - 1 < 40  # the rows before the robot was found quiet (how many: the machine's load), not all
    assert end.stamp - begin.stamp < 2.0  # ended early, on the robot's clock as last seen


async def test_the_arm_stops_where_it_is_when_asked_and_the_queue_is_dropped(agents: Agents, sdk_port: int) -> None:
    received: list[object] = []
    motion = agents.client.subscribe(Keys.MOTION)
    states = agents.client.subscribe(Keys.JOINT_STATES)
    async with driver_both_ways(sdk_port, received) as joints:
        body = await agents.start(Ros2BodyAgent, "body", {"robot_quiet_s": 10.0})
        await eventually(lambda: body.angles._publisher.matching_status.matching and
                         joints.pub.matching_status.matching, what="both sides matched")
        await agents.client.subscribed(Keys.STOP_ARM)
        publish_state(joints, ROBOT, [0.0, 0.0, 0.0, 0.3, -0.1, 0.2, 0.9, 0.0], sec=40)
        await states.next()
        rows = np.tile([0.5, -0.3, 1.0, 0.8], (100, 1))  # 5 s at 20 Hz, and a second one queued behind it
        for command_id in ("first", "second"):
            agents.client.publish(Keys.JOINT_TRAJECTORY, JointTrajectoryCommand(
                command_id=command_id, rate_hz=20.0, names=ARM, positions=NDArray.from_numpy(rows)))
        begin = await motion.next()
        await eventually(lambda: len(received) >= 3, what="the motion under way")
        agents.client.publish(Keys.STOP_ARM, StopRequest(reason="test"))
        end = await motion.next(timeout=3.0)
        await eventually(lambda: received[-1].joint_angles.tolist() == pytest.approx([0.3, -0.1, 0.2, 0.9]),
                         what="the hold target")
        await asyncio.sleep(0.5)  # the second command would have begun by now
    assert [(m.command_id, m.phase) for m in motion.messages] == [("first", "begin"), ("first", "end")]
    assert end.stamp - begin.stamp < 5.0 and len(received) < 100


HELD = [0.3, -0.1, 0.2, 0.9]  #: the arm as the robot last said it was, in the commander tests


async def test_no_joint_command_is_sent_while_a_person_teaches_by_hand(agents: Agents, sdk_port: int) -> None:
    """A session of teaching by hand stops the motion under way (the arm held where measured) and
    drops every command until it is done; then commands are performed again."""
    received: list[object] = []
    motion = agents.client.subscribe(Keys.MOTION)
    errors = agents.client.subscribe(RuntimeKeys.ERRORS)
    states = agents.client.subscribe(Keys.JOINT_STATES)
    rows = np.tile([0.5, -0.3, 1.0, 0.8], (100, 1))  # 5 s at 20 Hz

    def command(command_id: str, n: int = 100) -> JointTrajectoryCommand:
        return JointTrajectoryCommand(command_id=command_id, rate_hz=20.0, names=ARM, positions=NDArray.from_numpy(rows[:n]))

    async with driver_both_ways(sdk_port, received) as joints:
        body = await agents.start(Ros2BodyAgent, "body", {"robot_quiet_s": 10.0})
        await eventually(lambda: body.angles._publisher.matching_status.matching and
                         joints.pub.matching_status.matching, what="both sides matched")
        await agents.client.subscribed(Keys.TEACHING_SESSION)
        publish_state(joints, ROBOT, [0.0, 0.0, 0.0, 0.3, -0.1, 0.2, 0.9, 0.0], sec=40)
        await states.next()
        agents.client.publish(Keys.JOINT_TRAJECTORY, command("under-way"))
        await eventually(lambda: len(received) >= 3, what="the motion under way")
        agents.client.publish(Keys.TEACHING_SESSION, TeachingSession(episode="fold1", phase="learn"))
        await motion.until(lambda m: m.command_id == "under-way" and m.phase == "end", timeout=3.0, what="its end")
        await eventually(lambda: received[-1].joint_angles.tolist() == pytest.approx(HELD), what="the hold target")
        sent = len(received)
        agents.client.publish(Keys.JOINT_TRAJECTORY, command("while-held"))
        await errors.until(lambda e: "while-held dropped: a person teaches by hand" in e.error, what="the refusal")
        assert len(received) == sent
        agents.client.publish(Keys.TEACHING_SESSION, TeachingSession(episode="fold1", phase="done"))
        await asyncio.sleep(0.3)
        agents.client.publish(Keys.JOINT_TRAJECTORY, command("after", n=2))
        await motion.until(lambda m: m.command_id == "after" and m.phase == "end", what="a command performed again")
    assert any("a person teaches by hand (session fold1)" in e.error for e in errors.messages)  # the stopped motion
    assert len(received) == sent + 1 + 2 + 1  # the way in, its two rows, the last again


@pytest.mark.parametrize("goes", ["stops", "is killed", "loses the bus"])
async def test_a_motion_stops_with_the_arm_held_when_its_commander_goes(agents: Agents, sdk_port: int,
                                                                        goes: str) -> None:
    """A real agent commands two 5 s motions and goes away in the middle of the first: it closes its
    session, is killed with no goodbye (in a process of its own), or the bus it and the body share
    goes down (its router closed) while the robot's stays. The body holds the arm where it was last
    measured and drops the queued motion."""
    received: list[object] = []
    motion = agents.client.subscribe(Keys.MOTION)
    errors = agents.client.subscribe(RuntimeKeys.ERRORS)
    states = agents.client.subscribe(Keys.JOINT_STATES)
    params = {"rows": 100, "rate_hz": 20.0, "count": 2}
    # "loses the bus": the commander a client of a bus router of its own (a client reaches the others
    # only through its router; a peer would link to the body directly), the body linked to that router
    # and to the robot's (the test's, where the sdk and the test's client are)
    bus = Router(namespace=agents.namespace) if goes == "loses the bus" else None
    try:
        async with driver_both_ways(sdk_port, received) as joints:
            body_zenoh = agents.settings().model_copy(update={"connect": [agents.endpoint, bus.endpoint]}) \
                if bus else None
            body = await agents.start(Ros2BodyAgent, "body", {"robot_quiet_s": 10.0}, zenoh=body_zenoh)
            await eventually(lambda: body.angles._publisher.matching_status.matching and
                             joints.pub.matching_status.matching, what="both sides matched")
            publish_state(joints, ROBOT, [0.0, 0.0, 0.0, *HELD, 0.0], sec=50)
            await states.next()
            if bus:
                await agents.start(Commander, "commander", params, zenoh=bus.settings(mode="client"))
            else:
                commander = await agents.spawn(Commander, "commander", params)
            begin = await motion.next(timeout=15.0)
            await eventually(lambda: len(received) >= 3, what="the motion under way")
            if bus:
                bus.close()
            elif goes == "stops":
                await commander.stop()
            else:
                commander.kill()
            end = await motion.next(timeout=5.0)
            stopped = await errors.until(lambda e: "its sender commander is gone" in e.error,
                                         what="the stop reported")
            dropped = await errors.until(lambda e: "commander-1 dropped" in e.error, what="the queued one dropped")
            await eventually(lambda: received[-1].joint_angles.tolist() == pytest.approx(HELD),
                             what="the hold target")
            await asyncio.sleep(0.3)  # the second motion would have begun by now
    finally:
        if bus:
            bus.close()
    assert [(m.command_id, m.phase) for m in motion.messages] == [("commander-0", "begin"), ("commander-0", "end")]
    assert stopped.key == dropped.key == Keys.JOINT_TRAJECTORY.key(agents.namespace)
    assert "arm held" in stopped.error
    assert len(received) - 1 < 100 and end.stamp - begin.stamp < 5.0  # not the whole motion


async def test_what_the_body_is_asked_to_say_goes_out_on_speech(agents: Agents, sdk_port: int) -> None:
    heard: list[object] = []
    speech = await asyncio.to_thread(ROS2Subscriber, "/speech", "std_msgs/msg/String", heard.append,
                                     node_name="naoqi_driver", router_port=sdk_port)
    try:
        body = await agents.start(Ros2BodyAgent, "body")
        await eventually(lambda: body.speech._publisher.matching_status.matching, what="the driver's /speech")
        await agents.client.subscribed(Keys.SAY)
        agents.client.publish(Keys.SAY, SayRequest(text="I learned that this one makes you happy"))
        await eventually(lambda: heard, what="the words")
    finally:
        speech.close()
    assert [m.data for m in heard] == ["I learned that this one makes you happy"]


async def test_the_robots_side_lists_the_body_as_a_node_with_its_topics(agents: Agents, sdk_port: int) -> None:
    """What `ros2 node list` / `ros2 topic list -v` are made of, read from the robot's (the sdk's) session."""
    await agents.start(Ros2BodyAgent, "body", {"node_name": "cil_body", "namespace": "/nao"})
    driver = await asyncio.to_thread(ROS2Publisher, "/joint_states", JOINT_STATE, node_name="naoqi_driver",
                                     router_port=sdk_port)
    try:
        def listed() -> set[tuple[str, str, str | None]]:
            replies = driver.session_mgr.session.liveliness().get("@ros2_lv/0/**", timeout=1.0)
            entities = [parse_token(str(r.ok.key_expr)) for r in replies if r.ok is not None]
            return {(e.kind, e.namespace, e.topic) for e in entities if e.node == "cil_body"}

        expected = {("NN", "/nao", None), ("MP", "/nao", "/joint_angles"), ("MP", "/nao", "/speech"),
                    ("MS", "/nao", "/joint_states"), ("MS", "/nao", "/head_touch"),
                    ("MS", "/nao", "/camera/front/image_raw")}
        await eventually(lambda: listed() == expected, what="the body's node and endpoints")
    finally:
        driver.close()
