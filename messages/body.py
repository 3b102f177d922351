"""What the robot's body publishes and takes: joint states, touches, camera frames, motor commands."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from cil.runtime.schemas import Message
from cil.runtime.wire import Image, NDArray


class JointState(Message):
    """Measured joint angles of the right arm, published at the perception rate."""

    stamp: float = Field(description="simulation time, s")
    seq: int = Field(ge=0, description="sample counter since the body started")
    names: tuple[str, ...] = Field(max_length=32)
    positions: tuple[float, ...] = Field(max_length=32)
    hand: tuple[float, float, float] | None = Field(default=None, description="hand in torso frame, m")

    def check(self) -> None:
        """Raise ValueError unless there is one position per name.

        A method, not a model validator: an after-validator costs 1.2 us per message (40 % of
        decoding this one), and joint states are the busiest stream; consumers call it.
        """
        if len(self.names) != len(self.positions):
            raise ValueError(f"{len(self.positions)} positions for {len(self.names)} names")


class TactileEvent(Message):
    """The head tactile sensor changed state (touched by the third agent)."""

    stamp: float
    pressed: bool
    sensor: Literal["front", "middle", "rear"] = "middle"


class CameraFrame(Message):
    """A frame the robot sees: from its head camera or the scene as rendered for it."""

    stamp: float
    source: str = Field(description="who produced it: body camera or scene renderer")
    image: Image


class HandPathCommand(Message):
    """Kinesthetic guidance: the teacher moves the robot's hand through these points."""

    command_id: str
    rate_hz: float = Field(gt=0, le=1000, description="rate of the points; the body resamples to its physics rate")
    points: NDArray = Field(description="(N, 3) float, hand positions in the torso frame, m")
    start_pose: dict[str, float] = Field(default_factory=dict, description="joint angles to hold at the start, rad")


class JointTrajectoryCommand(Message):
    """Joint targets the body follows (regeneration or replay of a recorded demonstration)."""

    command_id: str
    rate_hz: float = Field(gt=0, le=1000)
    names: tuple[str, ...]
    positions: NDArray = Field(description="(T, len(names)) float, rad")
    by: Literal["robot", "teacher"] = Field(
        default="robot", description="robot: its own motion (regeneration); teacher: replay of a recording")
    sender: str | None = Field(
        default=None, min_length=1, description="the agent name of who commands it: a body on a real robot stops "
        "the motion when that agent's liveliness goes mid-motion (None: nobody to watch)")


class StopRequest(Message):
    """Stop the arm where it is now and drop the joint commands queued behind the current one."""

    reason: str = Field(default="", max_length=200, description="why, for the logs and the error key")


class SayRequest(Message):
    """Words for the robot to say: what it learned, for one (the ROS 2 body puts them on ``/speech``)."""

    text: str = Field(min_length=1, max_length=500)


class MotionStatus(Message):
    """The body started or finished executing a command: spans the robot's own motions."""

    command_id: str
    phase: Literal["begin", "end"]
    stamp: float
    kind: Literal["guided", "commanded"]
    by: Literal["robot", "teacher"] = Field(description="whose motion: the robot's own, or the teacher's")
    frames: int = Field(default=0, description="joint states published during the motion (on end)")


class TouchRequest(Message):
    """A caress on the robot's head tactile sensor, asked of the body by the third agent."""

    duration_s: float = Field(default=0.5, gt=0, le=10)


class CameraRequest(Message):
    width: int = Field(default=160, gt=0, le=1280)
    height: int = Field(default=120, gt=0, le=960)


class ArmRequest(Message):
    """Take the robot's arm before guiding it, give it back after (``body/arm``): the body lets one
    guide it at a time, the others wait in turn."""

    holder: str = Field(min_length=1, description="who asks: the agent name of the teacher")
    take: bool = Field(description="true: take the arm (or keep it); false: give it back")


class ArmReply(Message):
    """Who guides the arm now, and whether the asker does."""

    granted: bool = Field(description="the asker holds the arm (after a give-back: false)")
    holder: str | None = Field(description="who holds it; None: nobody")
    waiting: tuple[str, ...] = Field(default=(), description="who waits for it, in the order they get it")
