"""The ROS 2 body's core: the driver's whole-robot JointState to the body's right arm, and the body's
joint trajectories to JointAnglesWithSpeed targets clamped to the NAO's limits with a capped speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cil.agents.ros2_body.core import (
    ARM_JOINTS,
    JointTarget,
    RateGate,
    RobotInputError,
    arm_joint_state,
    hold_target,
    image_bgr,
    joint_targets,
    off_target,
    ros_stamp,
    tactile_event,
)
from cil.messages.body import JointState, JointTrajectoryCommand
from cil.runtime.wire import NDArray
from cil.sim.kinematics import hand_positions
from cil.sim.nao_model import RIGHT_ARM_LIMITS

#: what naoqi_driver2 publishes first: head, then the left arm, then the right (order is the driver's)
DRIVER_NAMES = ["HeadYaw", "HeadPitch", "LShoulderPitch", "LShoulderRoll", "RElbowRoll", "RShoulderPitch",
                "RWristYaw", "RElbowYaw", "RShoulderRoll"]


def driver_positions(**arm: float) -> list[float]:
    values = dict.fromkeys(DRIVER_NAMES, 0.01) | arm
    return [values[n] for n in DRIVER_NAMES]


def test_the_arm_is_taken_out_of_the_whole_robot_in_perceptions_order() -> None:
    positions = driver_positions(RShoulderPitch=0.5, RShoulderRoll=-0.3, RElbowYaw=1.2, RElbowRoll=0.8)
    state = arm_joint_state(DRIVER_NAMES, positions, stamp=ros_stamp(12, 500_000_000), seq=3)
    assert state.names == ARM_JOINTS == ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll")
    assert state.positions == (0.5, -0.3, 1.2, 0.8)
    assert (state.stamp, state.seq) == (12.5, 3)
    assert state.hand == pytest.approx(hand_positions(np.array([[0.5, -0.3, 1.2, 0.8]]))[0].tolist())
    state.check()


def test_a_non_finite_angle_outside_the_arm_is_no_concern() -> None:
    positions = driver_positions(HeadYaw=math.nan)
    assert len(arm_joint_state(DRIVER_NAMES, positions, 0.0, 0).positions) == 4


@pytest.mark.parametrize(("names", "positions", "match"), [
    (DRIVER_NAMES[:4], [0.0] * 4, "lacks RShoulderPitch, RShoulderRoll, RElbowYaw, RElbowRoll"),
    ([n for n in DRIVER_NAMES if n != "RElbowRoll"], [0.0] * 8, r"lacks RElbowRoll \(has 8 joints"),
    (DRIVER_NAMES, driver_positions(RElbowYaw=math.nan), "non-finite angles: RElbowYaw=nan"),
    (DRIVER_NAMES, driver_positions(RShoulderPitch=math.inf, RElbowRoll=-math.inf),
     "non-finite angles: RShoulderPitch=inf, RElbowRoll=-inf"),
    (DRIVER_NAMES, [0.0] * 3, "3 positions for 9 names"),
])
def test_bad_joint_states_are_refused_by_name(names: list[str], positions: list[float], match: str) -> None:
    with pytest.raises(RobotInputError, match=match):
        arm_joint_state(names, positions, 0.0, 0)


@pytest.mark.parametrize(("button", "state", "sensor", "pressed"), [
    (1, 1, "front", True), (2, 0, "middle", False), (3, 1, "rear", True),
])
def test_head_touches_become_tactile_events(button: int, state: int, sensor: str, pressed: bool) -> None:
    event = tactile_event(button, state, stamp=7.5)
    assert (event.sensor, event.pressed, event.stamp) == (sensor, pressed, 7.5)


@pytest.mark.parametrize(("button", "state", "match"), [(0, 1, "button 0 is none of"), (4, 1, "button 4"),
                                                        (1, 2, "state 2 is neither")])
def test_unknown_head_touches_are_refused(button: int, state: int, match: str) -> None:
    with pytest.raises(RobotInputError, match=match):
        tactile_event(button, state, 0.0)


def command(rows: list[list[float]], rate_hz: float = 50.0, names=ARM_JOINTS) -> JointTrajectoryCommand:
    return JointTrajectoryCommand(command_id="c1", rate_hz=rate_hz, names=names,
                                  positions=NDArray.from_numpy(np.array(rows, dtype=np.float64)))


def test_targets_are_clamped_to_the_naos_limits() -> None:
    limits = [RIGHT_ARM_LIMITS[n] for n in ARM_JOINTS]
    inside = [0.5, -0.3, 1.0, 0.8]
    beyond = [3.0, 1.0, -3.0, 0.0]  # every joint past one of its limits
    plan = joint_targets(command([inside, beyond]), max_speed=0.3, min_speed=0.01)
    assert plan.clamped == 4 and plan.rate_hz == 50.0
    first, second = plan.targets
    assert first.names == ARM_JOINTS and first.angles.dtype == np.float32
    assert first.angles.tolist() == pytest.approx(inside)
    assert second.angles.tolist() == pytest.approx([limits[0].upper, limits[1].upper, limits[2].lower,
                                                    limits[3].lower])


def test_speed_is_what_the_step_needs_within_the_cap_and_the_floor() -> None:
    pitch = RIGHT_ARM_LIMITS["RShoulderPitch"].velocity
    rate = 10.0
    slow = 0.05 * pitch / rate  # a pitch step that needs 5 % of its maximum speed
    rows = [[0.0, 0.0, 0.0, 0.5], [slow, 0.0, 0.0, 0.5], [slow, 0.0, 0.0, 0.5], [slow + 1.5, 0.0, 0.0, 0.5]]
    plan = joint_targets(command(rows, rate_hz=rate), max_speed=0.3, min_speed=0.02)
    assert [t.speed for t in plan.targets] == pytest.approx([0.3, 0.05, 0.02, 0.3])
    assert plan.clamped == 0


def test_the_first_row_is_reached_from_the_measured_start() -> None:
    elbow = RIGHT_ARM_LIMITS["RElbowRoll"].velocity
    start = dict(zip(ARM_JOINTS, [0.0, 0.0, 0.0, 0.5], strict=True))
    step = 0.1 * elbow / 50.0
    plan = joint_targets(command([[0.0, 0.0, 0.0, 0.5 + step]]), max_speed=0.5, min_speed=0.01, start=start)
    assert plan.targets[0].speed == pytest.approx(0.1)


@pytest.mark.parametrize(("make", "match"), [
    (lambda: joint_targets(command([[0.0] * 2], names=("RShoulderPitch", "HeadYaw")), 0.3, 0.01),
     "no joint limits for HeadYaw"),
    (lambda: joint_targets(command([[0.0, math.nan, 0.0, 0.5]]), 0.3, 0.01), "non-finite joint angles"),
    (lambda: joint_targets(command([[0.0] * 3]), 0.3, 0.01),
     r"shape \[1, 3\], not \(T >= 1, 4\)"),
    (lambda: joint_targets(command([[0.0] * 4]), 0.3, 0.5), "min_speed"),
    (lambda: joint_targets(command([[0.0] * 4]), 1.5, 0.1), "<= 1"),
    (lambda: joint_targets(command([[0.0] * 4]), 0.3, 0.01, start={"RShoulderPitch": 0.0}),
     "start angles lack RShoulderRoll"),
])
def test_bad_commands_are_refused(make, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make()


def test_images_become_bgr_whatever_the_encoding_and_row_padding() -> None:
    bgr = np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3)
    padded = np.zeros((4, 6 * 3 + 2), dtype=np.uint8)
    padded[:, :18] = bgr.reshape(4, 18)
    assert np.array_equal(image_bgr("bgr8", 6, 4, 20, padded.tobytes()), bgr)
    assert np.array_equal(image_bgr("rgb8", 6, 4, 18, bgr[:, :, ::-1].tobytes()), bgr)
    grey = image_bgr("mono8", 6, 4, 6, bytes(range(24)))
    assert grey.shape == (4, 6, 3) and np.array_equal(grey[:, :, 0], grey[:, :, 2])
    assert image_bgr("bgr8", 6, 4, 18, bgr.tobytes(), size=(3, 2)).shape == (2, 3, 3)


@pytest.mark.parametrize(("args", "match"), [
    (("yuv422", 6, 4, 12, bytes(48)), "encoding 'yuv422' is none of bgr8, rgb8, mono8"),
    (("bgr8", 6, 4, 10, bytes(40)), "row step 10 is not a valid layout"),
    (("bgr8", 6, 4, 18, bytes(71)), "needs 72 bytes, has 71"),
])
def test_bad_images_are_refused(args: tuple, match: str) -> None:
    with pytest.raises(RobotInputError, match=match):
        image_bgr(*args)


def test_the_gate_thins_frames_to_its_rate_by_their_stamps() -> None:
    gate = RateGate(5.0)  # one frame per 0.2 s
    stamps = [k / 30 for k in range(31)]  # a 30 Hz camera for one second
    passed = [s for s in stamps if gate.passes(s)]
    assert passed == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    assert gate.passes(1.5) and not gate.passes(1.6) and gate.passes(1.7)  # a gap: the grid starts anew
    assert gate.passes(0.1)  # the clock went back (the robot restarted): start over


def test_a_slow_camera_passes_every_frame() -> None:
    gate = RateGate(5.0)
    assert all(gate.passes(k * 0.5) for k in range(5))


def test_the_hold_target_is_the_last_measured_pose_within_the_limits() -> None:
    state = arm_joint_state(ARM_JOINTS, [0.5, -0.3, 1.0, 0.0], stamp=0.0, seq=0)  # RElbowRoll below its limit
    hold = hold_target(state, speed=0.2)
    assert hold.names == ARM_JOINTS and hold.speed == 0.2 and hold.angles.dtype == np.float32
    assert hold.angles.tolist() == pytest.approx([0.5, -0.3, 1.0, RIGHT_ARM_LIMITS["RElbowRoll"].lower])


def test_the_agents_params_refuse_what_ros_2_would_not_take() -> None:
    from pydantic import ValidationError

    from cil.agents.ros2_body.agent import Ros2BodyParams

    assert Ros2BodyParams(namespace="nao/").namespace == "/nao"
    for bad, match in [({"camera_topic": "camera front"}, "not a ROS 2 name"), ({"namespace": "a b"}, "namespace"),
                       ({"distribution": "foxy"}, "distribution"), ({"min_speed": 0.5, "max_speed": 0.3}, "above"),
                       ({"max_speed": 1.5}, "max_speed")]:
        with pytest.raises(ValidationError, match=match):
            Ros2BodyParams(**bad)


def test_the_agents_check_names_the_missing_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    from cil.agents.ros2_body.agent import Ros2BodyAgent, Ros2BodyParams

    assert Ros2BodyAgent.check(Ros2BodyParams()) == []
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "rosbags" else real(name, *a))
    (problem,) = Ros2BodyAgent.check(Ros2BodyParams())
    assert "rosbags" in problem.what and problem.fix == "pip install 'conceptual-imitation[ros2]'"


def test_how_far_the_arm_is_from_a_target_is_its_worst_joint_by_name() -> None:
    state = JointState(stamp=0.0, seq=0, names=ARM_JOINTS, positions=(0.1, -0.2, 0.3, 0.4))
    target = JointTarget(tuple(reversed(ARM_JOINTS)), np.array([0.4, 0.3, -0.25, 0.1], dtype=np.float32), 0.3)
    assert off_target(state, target) == pytest.approx(0.05, abs=1e-6)
    with pytest.raises(ValueError, match="lacks HeadYaw"):
        off_target(state, JointTarget(("HeadYaw",), np.zeros(1, dtype=np.float32), 0.3))
