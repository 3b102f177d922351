"""The ROS 2 body's pure core: the NAO driver's joint messages to the body's, and back.

The robot's side (naoqi_driver2) publishes every joint of the robot in one ``sensor_msgs/JointState``
and takes targets as ``naoqi_bridge_msgs/JointAnglesWithSpeed`` (angles and one speed, a fraction of
each joint's maximum speed). The body's side speaks ``messages.body.JointState`` of the right arm
(the paper's four joints, in perception's column order) and ``JointTrajectoryCommand`` rows at a
rate. This module maps one to the other on plain values: no Zenoh, no rosbags, no pydantic, so the
mapping is tested without a robot and the agent's shell stays thin.

What the robot sends is checked, not trusted: a joint state lacking one of the arm's joints, or
with a non-finite angle for one, is a ``RobotInputError`` (the shell reports it on the error key and
publishes nothing for that sample). What we send is made safe: angles clamped to the NAO's joint
limits (``sim.nao_model``, the one place the project keeps them) and the speed capped.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from cil.messages.body import JointState, JointTrajectoryCommand, TactileEvent
from cil.sim.kinematics import hand_positions
from cil.sim.nao_model import PERCEIVED_JOINTS, RIGHT_ARM_LIMITS, Limit

#: The joints the body publishes, in the order perception reads them.
ARM_JOINTS: tuple[str, ...] = PERCEIVED_JOINTS
#: naoqi_bridge_msgs/HeadTouch's button constants (BUTTON_FRONT=1, ...) as the body's sensor names.
HEAD_BUTTONS: dict[int, str] = {1: "front", 2: "middle", 3: "rear"}
#: naoqi_bridge_msgs/HeadTouch's state constants: STATE_RELEASED=0, STATE_PRESSED=1.
HEAD_STATES: dict[int, bool] = {0: False, 1: True}


class RobotInputError(ValueError):
    """A message from the robot's side that the body cannot turn into its own (names what is wrong)."""


def ros_stamp(sec: int, nanosec: int) -> float:
    """A ROS ``builtin_interfaces/Time`` as seconds (the body's messages stamp in float seconds)."""
    return sec + nanosec * 1e-9


def arm_joint_state(names: Sequence[str], positions: Sequence[float] | np.ndarray, stamp: float, seq: int,
                    joints: Sequence[str] = ARM_JOINTS) -> JointState:
    """The body's ``JointState`` of ``joints`` from a driver's joint state of the whole robot.

    The driver's order and its other joints (head, legs, left arm) do not matter; a missing arm
    joint, a NaN or infinite angle for one, or a names/positions length mismatch raise
    ``RobotInputError``. With the paper's four joints the hand's position is filled in by forward
    kinematics (``sim.kinematics``), as the simulated body fills it from its physics.
    """
    if len(names) != len(positions):
        raise RobotInputError(f"joint state has {len(positions)} positions for {len(names)} names")
    index = {name: i for i, name in enumerate(names)}
    missing = [j for j in joints if j not in index]
    if missing:
        raise RobotInputError(f"joint state lacks {', '.join(missing)} (has {len(names)} joints: "
                              f"{', '.join(names[:8])}{'...' if len(names) > 8 else ''})")
    values = np.asarray([positions[index[j]] for j in joints], dtype=np.float64)
    bad = [f"{j}={v}" for j, v in zip(joints, values, strict=True) if not np.isfinite(v)]
    if bad:
        raise RobotInputError(f"joint state has non-finite angles: {', '.join(bad)}")
    hand = tuple(hand_positions(values[None, :])[0].tolist()) if tuple(joints) == PERCEIVED_JOINTS else None
    return JointState(stamp=stamp, seq=seq, names=tuple(joints), positions=tuple(values.tolist()), hand=hand)


def tactile_event(button: int, state: int, stamp: float) -> TactileEvent:
    """The body's ``TactileEvent`` for a driver's ``HeadTouch`` (which carries no stamp: the caller
    gives the robot's time). An unknown button or state is a ``RobotInputError``."""
    if button not in HEAD_BUTTONS:
        raise RobotInputError(f"head touch button {button} is none of {HEAD_BUTTONS} (naoqi_bridge_msgs/HeadTouch)")
    if state not in HEAD_STATES:
        raise RobotInputError(f"head touch state {state} is neither 0 (released) nor 1 (pressed)")
    return TactileEvent(stamp=stamp, pressed=HEAD_STATES[state], sensor=HEAD_BUTTONS[button])


#: sensor_msgs/Image encodings the body takes, with their channel count and the conversion to BGR
#: (None: none needed). naoqi_driver2's cameras publish bgr8 (rgb8 and mono8 for other sources).
IMAGE_ENCODINGS: dict[str, tuple[int, int | None]] = {"bgr8": (3, None), "rgb8": (3, cv2.COLOR_RGB2BGR),
                                                      "mono8": (1, cv2.COLOR_GRAY2BGR)}


def image_bgr(encoding: str, width: int, height: int, step: int, data: bytes | np.ndarray,
              size: tuple[int, int] | None = None) -> np.ndarray:
    """A ``sensor_msgs/Image``'s pixels as an HxWx3 BGR uint8 array, resized to ``size`` (w, h) if given.

    Rows may be padded (``step`` bytes each, at least width x channels). An encoding other than
    ``IMAGE_ENCODINGS`` or data that does not fill height x step is a ``RobotInputError``.
    """
    if encoding not in IMAGE_ENCODINGS:
        raise RobotInputError(f"image encoding {encoding!r} is none of {', '.join(IMAGE_ENCODINGS)}")
    channels, conversion = IMAGE_ENCODINGS[encoding]
    if width <= 0 or height <= 0 or step < width * channels:
        raise RobotInputError(f"image {width}x{height} {encoding} with row step {step} is not a valid layout")
    raw = np.frombuffer(data, dtype=np.uint8) if isinstance(data, (bytes, bytearray)) else np.asarray(data, np.uint8)
    if raw.size != height * step:
        raise RobotInputError(f"image {width}x{height} {encoding} (step {step}) needs {height * step} bytes, "
                              f"has {raw.size}")
    pixels = raw.reshape(height, step)[:, : width * channels].reshape(height, width, channels)
    bgr = pixels if conversion is None else cv2.cvtColor(pixels, conversion)
    if size is not None and (width, height) != size:
        bgr = cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(bgr)


#: ROS stamps are whole nanoseconds: stamps closer than this are the same time (float sums of periods are not exact).
_STAMP_RESOLUTION_S = 1e-9


class RateGate:
    """Passes at most one frame per ``1 / rate_hz`` of the frames' own stamps, whatever rate they come at.

    Perception reads each view it gets; a camera at 30 Hz would have it read six times what it
    needs. Stamps, not arrival times, decide, so a burst delayed by the network is thinned as it was
    taken. A stamp before the last one passed (the robot's clock restarted) starts over.
    """

    def __init__(self, rate_hz: float) -> None:
        if rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.period = 1.0 / rate_hz
        self._next: float | None = None
        self._last: float | None = None

    def passes(self, stamp: float) -> bool:
        """Whether the frame stamped ``stamp`` goes on (then the next one is due a period later)."""
        if self._last is not None and stamp < self._last:  # the robot's clock restarted
            self._next = None
        if self._next is not None and stamp < self._next - _STAMP_RESOLUTION_S:
            return False
        # frames keep to the first one's grid (no drift from jitter) unless one came a period late
        late = self._next is None or stamp >= self._next + self.period
        self._next = stamp + self.period if late else self._next + self.period
        self._last = stamp
        return True


@dataclass(frozen=True)
class JointTarget:
    """One ``JointAnglesWithSpeed``'s content: absolute angles (rad, float32 as the message) and speed."""

    names: tuple[str, ...]
    angles: np.ndarray
    speed: float


@dataclass(frozen=True)
class TargetPlan:
    """A trajectory as the targets to send, one per row at ``rate_hz``, and how many angles were clamped."""

    targets: tuple[JointTarget, ...]
    rate_hz: float
    clamped: int


def hold_target(state: JointState, speed: float, limits: Mapping[str, Limit] = RIGHT_ARM_LIMITS) -> JointTarget:
    """The target that stops the arm where it was last measured (within ``limits``): what the body
    sends when a motion must end before its last row."""
    lower, upper, _ = _limits(state.names, limits)
    angles = np.clip(np.asarray(state.positions, dtype=np.float64), lower, upper)
    return JointTarget(tuple(state.names), angles.astype(np.float32), speed)


def off_target(state: JointState, target: JointTarget) -> float:
    """How far (rad) the measured arm is from ``target``: its worst joint. The body waits for this to
    fall within a tolerance before a motion begins (the arm brought to its first posture) and before
    it ends (the arm has reached the last): with the speed capped the arm lags the targets sent."""
    measured = dict(zip(state.names, state.positions, strict=True))
    missing = [n for n in target.names if n not in measured]
    if missing:
        raise ValueError(f"the measured state lacks {', '.join(missing)}")
    return float(np.max(np.abs(np.array([measured[n] for n in target.names]) - target.angles)))


def _limits(names: Sequence[str], limits: Mapping[str, Limit]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    unknown = [n for n in names if n not in limits]
    if unknown:
        raise ValueError(f"no joint limits for {', '.join(unknown)}: the body commands {', '.join(limits)}")
    rows = [limits[n] for n in names]
    return (np.array([r.lower for r in rows]), np.array([r.upper for r in rows]),
            np.array([r.velocity for r in rows]))


def joint_targets(command: JointTrajectoryCommand, max_speed: float, min_speed: float,
                  start: Mapping[str, float] | None = None,
                  limits: Mapping[str, Limit] = RIGHT_ARM_LIMITS) -> TargetPlan:
    """The ``JointAnglesWithSpeed`` targets that perform ``command``, one per row.

    Each row is clamped into ``limits``. Its speed is what reaching it from the previous row in one
    period (1/rate_hz) asks of the most-pressed joint, as a fraction of that joint's maximum
    velocity, kept within [min_speed, max_speed]: the cap holds however fast the trajectory is (the
    arm then lags it), the floor keeps a still row from asking for speed 0. The first row is
    reached from ``start`` (the measured angles) when given, else at ``max_speed``.
    Raises ValueError for a joint without limits, a shape that is not (T, len(names)) or a non-finite angle.
    """
    if not 0 < min_speed <= max_speed <= 1:
        raise ValueError(f"speeds must satisfy 0 < min_speed ({min_speed}) <= max_speed ({max_speed}) <= 1")
    names = tuple(command.names)
    lower, upper, velocity = _limits(names, limits)
    rows = command.positions.to_numpy().astype(np.float64)
    if rows.ndim != 2 or rows.shape[1] != len(names) or rows.shape[0] < 1:
        raise ValueError(f"command {command.command_id}: positions of shape {list(rows.shape)}, "
                         f"not (T >= 1, {len(names)})")
    if not np.isfinite(rows).all():
        raise ValueError(f"command {command.command_id}: non-finite joint angles")
    clipped = np.clip(rows, lower, upper)
    clamped = int(np.count_nonzero(clipped != rows))
    if start is not None:
        missing = [n for n in names if n not in start]
        if missing:
            raise ValueError(f"start angles lack {', '.join(missing)}")
        previous = np.clip([start[n] for n in names], lower, upper)
        steps = np.abs(np.diff(np.vstack([previous, clipped]), axis=0))
        needed = (steps * command.rate_hz / velocity).max(axis=1)
    else:
        steps = np.abs(np.diff(clipped, axis=0))
        needed = np.concatenate([[max_speed], (steps * command.rate_hz / velocity).max(axis=1)])
    speeds = np.clip(needed, min_speed, max_speed)
    targets = tuple(JointTarget(names, row.astype(np.float32), float(speed))
                    for row, speed in zip(clipped, speeds, strict=True))
    return TargetPlan(targets, command.rate_hz, clamped)
