"""The ROS 2 body closing the loop with the stand-in NAO (sim/ros2_standin.py): pybullet behind
zenoh-ros2-sdk, so neither side's wire is checked only against itself. A trajectory the body is
commanded goes out as /joint_angles, moves the simulated arm, and comes back as the body's joint
states. Real Zenoh on loopback, multicast scouting off."""

from __future__ import annotations

import asyncio
import itertools
import threading

import cv2
import numpy as np
import pytest

from cil.agents.ros2_body.agent import Ros2BodyAgent
from cil.messages import JointTrajectoryCommand, Keys, SayRequest
from cil.runtime.wire import NDArray
from cil.sim.nao import REST_POSE
from cil.sim.nao_model import PERCEIVED_JOINTS
from cil.sim.ros2_standin import StandInNao, approach
from cil.testing import Agents, eventually

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def test_a_target_is_approached_at_the_speed_fraction_of_each_joints_maximum() -> None:
    step = approach(np.array([0.0, 0.0]), np.array([1.0, -0.001]), speed=0.5, max_velocity=np.array([2.0, 2.0]),
                    dt=0.1)
    assert step.tolist() == pytest.approx([0.1, -0.001])  # 0.5 x 2 rad/s x 0.1 s, and the short one reached


async def test_a_commanded_trajectory_moves_the_stand_ins_arm(agents: Agents, sdk_port: int) -> None:
    states = agents.client.subscribe(Keys.JOINT_STATES)
    motion = agents.client.subscribe(Keys.MOTION)
    body = await agents.start(Ros2BodyAgent, "body", {"max_speed": 0.5, "robot_quiet_s": 2.0})
    robot = await asyncio.to_thread(StandInNao, sdk_port, rate_hz=50.0, speedup=2.0)
    stop = threading.Event()
    served = asyncio.get_running_loop().run_in_executor(None, robot.run, stop)
    try:
        rest = await states.next(timeout=20.0)
        assert rest.positions == pytest.approx([REST_POSE[n] for n in PERCEIVED_JOINTS], abs=0.05)
        await eventually(lambda: body.angles._publisher.matching_status.matching, what="the stand-in's /joint_angles")
        await agents.client.subscribed(Keys.JOINT_TRAJECTORY)
        goal = np.array([0.6, -0.6, 1.0, 0.6])
        rows = np.linspace(np.array(rest.positions), goal, 21)  # 1 s at 20 Hz
        agents.client.publish(Keys.JOINT_TRAJECTORY, JointTrajectoryCommand(
            command_id="reach", rate_hz=20.0, names=PERCEIVED_JOINTS, positions=NDArray.from_numpy(rows)))
        await motion.until(lambda m: m.phase == "end", timeout=10.0, what="the motion's end")
        await states.until(lambda s: np.allclose(s.positions, goal, atol=0.05), timeout=10.0,
                           what="the arm at the goal")
    finally:
        stop.set()
        await served
        await asyncio.to_thread(robot.close)
    assert robot.targets_taken == 1 + 21 + 1  # the way in to its first row, each row, the last again at the cap


async def test_the_stand_ins_caress_camera_and_speech_meet_the_body(agents: Agents, sdk_port: int) -> None:
    tactile = agents.client.subscribe(Keys.TACTILE)
    views = agents.client.subscribe(Keys.SCENE_VIEW)
    body = await agents.start(Ros2BodyAgent, "body", {"view_rate_hz": 5.0, "view_width": 80, "view_height": 60})
    robot = await asyncio.to_thread(StandInNao, sdk_port, rate_hz=50.0, speedup=2.0, camera_rate_hz=10.0)
    stop = threading.Event()
    served = asyncio.get_running_loop().run_in_executor(None, robot.run, stop)
    try:
        await views.until(lambda v: True, timeout=20.0, what="a view from the stand-in's camera")
        # a touch before the first joint state is stamped by the wall clock (the body has no robot
        # clock yet): under load the camera's first frame can come first
        await eventually(lambda: body.latest is not None, what="the stand-in's first joint state")
        await agents.client.subscribed(Keys.SAY)
        # a put before the body's /speech publisher knows the stand-in's subscriber reaches nobody
        await eventually(lambda: body.speech._publisher.matching_status.matching, what="the stand-in's /speech")
        agents.client.publish(Keys.SAY, SayRequest(text="that one makes you happy"))
        robot.touch(strokes=1)
        pressed = await tactile.until(lambda e: e.pressed, timeout=10.0, what="the caress")
        released = await tactile.until(lambda e: not e.pressed, timeout=10.0, what="its end")
        await views.until(lambda v: v.stamp >= released.stamp, timeout=10.0, what="views after the caress")
        await eventually(lambda: robot.said, what="the words on the stand-in's /speech")
        stop.set()
        await served
        # what the head camera renders now (the head has not moved), as the body resizes it: the
        # pybullet world has nothing before the head, so this is its background; the colour order is
        # held by test_ros2_body_agent's camera test (a red rgb8 frame)
        seen = await asyncio.to_thread(robot.sim.camera_image, *robot.camera_size)
    finally:
        stop.set()
        await served
        await asyncio.to_thread(robot.close)
    assert robot.said == ["that one makes you happy"]
    assert (pressed.sensor, released.sensor) == ("middle", "middle") and pressed.stamp < released.stamp
    stamps = [v.stamp for v in views.messages]
    assert all(b - a >= 0.2 - 1e-6 for a, b in itertools.pairwise(stamps))  # 10 Hz thinned to 5
    frame = views.messages[0]
    assert (frame.image.width, frame.image.height) == (80, 60)
    expected = cv2.resize(seen[:, :, ::-1], (80, 60), interpolation=cv2.INTER_AREA)
    assert np.abs(frame.image.to_bgr().astype(int) - expected).max() <= 1


async def test_a_hand_guiding_the_stand_ins_arm_is_what_the_body_publishes(agents: Agents, sdk_port: int) -> None:
    """Kinesthetic teaching on the robot's side: the joint stream the body publishes is the guided arm's."""
    states = agents.client.subscribe(Keys.JOINT_STATES)
    await agents.start(Ros2BodyAgent, "body")
    robot = await asyncio.to_thread(StandInNao, sdk_port, rate_hz=50.0, speedup=2.0)
    start = await asyncio.to_thread(robot.sim.hand_position)
    goal = start + np.array([0.08, 0.0, 0.10])  # forward and up, within reach
    stop = threading.Event()
    served = asyncio.get_running_loop().run_in_executor(None, robot.run, stop)
    try:
        await states.next(timeout=20.0)
        robot.guide(np.linspace(start, goal, 100))  # 1 s of physics steps
        await eventually(lambda: not robot.guiding, timeout=10.0, what="the guidance to end")
        await asyncio.sleep(0.3)
        stop.set()
        await served
        hand = await asyncio.to_thread(robot.sim.hand_position)
        final = await asyncio.to_thread(robot.angles, PERCEIVED_JOINTS)
        last = await states.until(lambda s: np.allclose(s.positions, final, atol=1e-3), timeout=5.0,
                                  what="the guided arm's last pose")
    finally:
        stop.set()
        await served
        await asyncio.to_thread(robot.close)
    assert np.linalg.norm(hand - goal) < 0.02  # the arm followed the hand
    assert np.linalg.norm(np.array(last.hand) - hand) < 0.015  # the body's FK hand is the physics' (wrist aside)
    moved = [s.positions for s in states.messages]
    assert np.abs(np.array(moved[-1]) - np.array(moved[0])).max() > 0.1  # and the body saw it move
