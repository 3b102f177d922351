"""ROS 2 body agent: a real NAO (naoqi_driver2 on rmw_zenoh) where the simulated body stands.

It is a ROS 2 node on the agent's own Zenoh session (``cil.runtime.ros2``: rmw_zenoh's keys,
attachments and liveliness tokens, so the robot's ``ros2 node list`` shows it): the driver's
``/joint_states`` become the right arm's ``body/joint_states``, its ``/head_touch`` the
``body/tactile`` events and its camera the ``scene/view`` (thinned to ``view_rate_hz`` by the
frames' stamps and resized), and the body's ``body/cmd/joints`` trajectories are sent as
``/joint_angles`` targets, one per row at the command's rate, bracketed by ``body/motion``
begin/end: the arm is first brought to the first row, and the end is marked once it has reached the
last, sent again at the cap (the speed cap makes the arm lag the rows), so that what perception cuts between the marks is the
motion, neither its way in from wherever the arm was nor short of its last posture. The mapping is the pure ``core``; this shell only moves messages. Whatever the robot's
side sends wrong (no attachment, bad CDR, a joint state without the arm's joints or with NaN
angles, an unknown button, an image of an unknown encoding or the wrong size) is reported on the
agent's error key; nothing else stops.

The arm is stopped, held where it was last measured, when asked (``body/cmd/stop``, which also drops
the queued commands), when the robot's joint states stop coming in the middle of a motion
(``robot_quiet_s``), and when the agent that commands the motion (the command's ``sender``) goes
away: its liveliness token is deleted when it closes or dies, and when this body's session loses
the bus it was heard on (Zenoh deletes the tokens of a lost link), so a real arm never goes on
with a motion nobody is there to follow up or stop. The commands it queued are dropped too. What
``body/cmd/say`` asks it to say goes out on ``/speech``.

While a person teaches by hand (``teacher/session`` is ``learn`` or ``test``: the operator has set
the arm's stiffness off and a hand holds it), the body sends no joint command: each is dropped
with an error, and a motion under way when the session starts stops.
"""

from __future__ import annotations

import asyncio
import importlib.util
import time
from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from cil.messages import (CameraFrame, JointState, JointTrajectoryCommand, Keys, MotionStatus, SayRequest, StopRequest,
                          TeachingSession)
from cil.runtime.agent import Agent
from cil.runtime.checks import Problem
from cil.runtime.ros2.interfaces import HEAD_TOUCH, IMAGE, JOINT_ANGLES, JOINT_STATE, STRING, Distribution
from cil.runtime.ros2.names import fully_qualified, normalized_namespace
from cil.runtime.wire import Image

if TYPE_CHECKING:  # imported by setup (rosbags is the ros2 extra)
    from cil.agents.ros2_body.core import JointTarget
    from cil.runtime.ros2.endpoints import Fault, Received, Ros2Node, Ros2Publisher

#: why a motion stops: asked (``"asked"``), or the key and reason to report
Stop = str | tuple[str, str]
#: the thread that puts on the robot's topics: a reliable put blocks under congestion, as the bus's
#: lossless puts do on its writer thread, never on the event loop
_ROS_LANE = "ros2"


class Ros2BodyParams(BaseModel):
    """Where the robot is on the ROS 2 graph and how hard the body may drive its arm."""

    model_config = ConfigDict(extra="forbid")

    distribution: Distribution = Field(default="jazzy",
                                       description="the robot's ROS 2 distribution: Humble puts no type hash in keys")
    domain_id: int = Field(default=0, ge=0, le=232, description="ROS_DOMAIN_ID of the robot's graph")
    namespace: str = Field(default="/", description="ROS namespace of this node (relative topics resolve in it)")
    node_name: str = Field(default="cil_body", pattern="^[A-Za-z_][A-Za-z0-9_]*$",
                           description="this node's name in `ros2 node list`")
    joint_states_topic: str = Field(default="/joint_states", description="naoqi_driver2's joint states")
    joint_angles_topic: str = Field(default="/joint_angles", description="naoqi_driver2's joint targets")
    head_touch_topic: str = Field(default="/head_touch", description="naoqi_driver2's head tactile buttons")
    speech_topic: str = Field(default="/speech", description="naoqi_driver2's text to speech (std_msgs/String)")
    camera_topic: str = Field(default="/camera/front/image_raw", description="naoqi_driver2's top camera")
    view_rate_hz: float = Field(default=5.0, gt=0, le=60,
                                description="camera frames per second of the robot's clock passed on as the scene view")
    view_width: int = Field(default=320, ge=16, le=1280, description="scene view width, px (frames are resized)")
    view_height: int = Field(default=240, ge=16, le=960, description="scene view height, px")
    max_speed: float = Field(default=0.3, gt=0, le=1,
                             description="cap on JointAnglesWithSpeed.speed (fraction of each joint's maximum speed)")
    min_speed: float = Field(default=0.02, gt=0, le=1,
                             description="floor on the speed of a target, so that a still row never asks for 0")
    arrive_tolerance: float = Field(default=0.05, gt=0, le=1,
                                    description="rad: the arm is at a target when every joint is this close")
    arrive_timeout_s: float = Field(default=5.0, ge=0, le=60,
                                    description="wait this long for the arm to reach a motion's first posture "
                                    "(before its begin) and its last (before its end); then go on")
    settle_s: float = Field(default=0.3, gt=0, le=5, description="an arm that moved less than settle_rad in this "
                            "long has stopped (short of a target it cannot reach: a limit, its own body)")
    settle_rad: float = Field(default=0.01, gt=0, le=0.5, description="see settle_s")
    robot_quiet_s: float = Field(default=0.5, gt=0, le=10,
                                 description="a motion stops (the arm held where last measured) when the robot's "
                                 "joint states have not come for this long")

    @field_validator("namespace")
    @classmethod
    def _a_namespace(cls, namespace: str) -> str:
        return normalized_namespace(namespace)

    @field_validator("joint_states_topic", "joint_angles_topic", "head_touch_topic", "speech_topic", "camera_topic")
    @classmethod
    def _a_topic(cls, topic: str) -> str:
        fully_qualified(topic)  # a ROS 2 name, or the error saying why not
        return topic

    @model_validator(mode="after")
    def _floor_below_cap(self) -> Ros2BodyParams:
        if self.min_speed > self.max_speed:
            raise ValueError(f"min_speed {self.min_speed} is above max_speed {self.max_speed}")
        return self


class Ros2BodyAgent(Agent):
    Params = Ros2BodyParams
    publishes = (Keys.JOINT_STATES, Keys.MOTION, Keys.TACTILE, Keys.SCENE_VIEW)
    subscribes = (Keys.JOINT_TRAJECTORY, Keys.STOP_ARM, Keys.SAY, Keys.TEACHING_SESSION)
    lanes = ("work", _ROS_LANE)
    imports = ("cil.runtime.ros2.endpoints", "cil.agents.ros2_body.core", "rosbags.typesys")
    params: Ros2BodyParams

    @classmethod
    def check(cls, params: BaseModel) -> list[Problem]:
        """rosbags (CDR and type hashes) is the ``ros2`` extra: without it nothing can be decoded."""
        if importlib.util.find_spec("rosbags") is None:
            return [Problem("distribution", "the ROS 2 body needs rosbags for CDR and type hashes, and it is "
                            "not installed", "pip install 'conceptual-imitation[ros2]'")]
        return []

    async def setup(self) -> None:
        from cil.agents.ros2_body.core import RateGate
        from cil.runtime.ros2.endpoints import Ros2Node
        from cil.runtime.ros2.interfaces import Interfaces

        p = self.params
        self.interfaces = await self.offload(Interfaces, p.distribution)
        self.seq = 0
        self.latest: JointState | None = None
        self.latest_at = 0.0  # monotonic time the latest joint state arrived
        self.view_gate = RateGate(p.view_rate_hz)
        self.commands: asyncio.Queue[JointTrajectoryCommand] = asyncio.Queue()
        self.performing: str | None = None  # the command being performed
        self.stop_asked = False
        #: agents whose liveliness token went (and has not come back): their commands are not followed
        self.departed: set[str] = set()
        self.by_hand: str | None = None  # the session of a person teaching by hand, while one holds the arm
        self.node: Ros2Node = Ros2Node(self.bus.session, self.interfaces, p.node_name, namespace=p.namespace,
                                       domain=p.domain_id)
        try:  # the node's declarations are the agent's own (the bus undeclares only its own)
            self.angles: Ros2Publisher = self.node.publisher(p.joint_angles_topic, JOINT_ANGLES)
            self.speech: Ros2Publisher = self.node.publisher(p.speech_topic, STRING)
            loop = asyncio.get_running_loop()
            self.node.subscription(p.joint_states_topic, JOINT_STATE, self._on_joint_state, self._on_fault,
                                   loop=loop)
            self.node.subscription(p.head_touch_topic, HEAD_TOUCH, self._on_head_touch, self._on_fault, loop=loop)
            self.node.subscription(p.camera_topic, IMAGE, self._on_image, self._on_fault, loop=loop)
        except BaseException:
            self.node.close()  # a setup that fails half-way releases what it took
            raise
        self.bus.subscribe(Keys.JOINT_TRAJECTORY, self.commands.put)
        self.bus.subscribe(Keys.STOP_ARM, self._on_stop)
        self.bus.subscribe(Keys.SAY, self._say)
        self.bus.subscribe(Keys.TEACHING_SESSION, self._on_session)
        self.bus.watch_agents(self._on_presence)

    async def teardown(self) -> None:
        self.node.close()

    # ---- the robot's side -> the body's keys
    def _on_fault(self, fault: Fault) -> None:
        self.bus.report_error(fault.key, f"{fault.kind}: {fault.detail}")

    def _on_joint_state(self, received: Received) -> None:
        from cil.agents.ros2_body.core import RobotInputError, arm_joint_state, ros_stamp

        message = received.message
        try:
            state = arm_joint_state(message.name, message.position,
                                    ros_stamp(message.header.stamp.sec, message.header.stamp.nanosec), self.seq)
        except RobotInputError as exc:
            self.bus.report_error(received.key, f"refused: {exc}")
            return
        self.seq += 1
        self.latest, self.latest_at = state, time.monotonic()
        self.bus.publish(Keys.JOINT_STATES, state)

    def _on_head_touch(self, received: Received) -> None:
        from cil.agents.ros2_body.core import RobotInputError, tactile_event

        try:
            event = tactile_event(received.message.button, received.message.state, self.stamp)
        except RobotInputError as exc:
            self.bus.report_error(received.key, f"refused: {exc}")
            return
        self.bus.publish(Keys.TACTILE, event)

    def _on_image(self, received: Received) -> None:
        from cil.agents.ros2_body.core import RobotInputError, image_bgr, ros_stamp

        message, p = received.message, self.params
        stamp = ros_stamp(message.header.stamp.sec, message.header.stamp.nanosec)
        if not self.view_gate.passes(stamp):
            return
        try:
            bgr = image_bgr(message.encoding, message.width, message.height, message.step, message.data,
                            size=(p.view_width, p.view_height))
        except RobotInputError as exc:
            self.bus.report_error(received.key, f"refused: {exc}")
            return
        self.bus.publish(Keys.SCENE_VIEW, CameraFrame(stamp=stamp, source=f"ros2:{p.camera_topic}",
                                                      image=Image.from_bgr(bgr)))

    # ---- the body's commands -> the robot's side
    @property
    def stamp(self) -> float:
        """The robot's clock now: its latest joint state's stamp plus the time since it arrived (the
        wall clock before any). Touches and motion marks carry it, so that perception matches them
        to the joint stream by the stream's own time."""
        if self.latest is None:
            return time.time()
        return self.latest.stamp + (time.monotonic() - self.latest_at)

    async def _on_presence(self, name: str, alive: bool) -> None:
        """Who is there to command the arm (the simulated body lends its arm by the same tokens)."""
        if alive:
            self.departed.discard(name)
        else:
            self.departed.add(name)  # a motion it commands stops at its next target (``_why_stop``)

    async def _on_session(self, session: TeachingSession) -> None:
        held = session.phase != "done"
        if held != (self.by_hand is not None):
            self.log.info("session %s %s: %s", session.episode, session.phase,
                          "a person holds the arm, no joint command is sent" if held else "the arm is the body's again")
        self.by_hand = session.episode if held else None

    async def run(self) -> None:
        while True:
            command = await self.commands.get()
            if self.by_hand is not None:
                self.bus.report_error(Keys.JOINT_TRAJECTORY.key(self.bus.namespace),
                                      f"command {command.command_id} dropped: a person teaches by hand "
                                      f"(session {self.by_hand})")
                continue
            if command.sender in self.departed:
                self.bus.report_error(Keys.JOINT_TRAJECTORY.key(self.bus.namespace),
                                      f"command {command.command_id} dropped: its sender {command.sender} is gone")
                continue
            try:
                await self._perform(command)
            except ValueError as exc:
                self.bus.report_error(Keys.JOINT_TRAJECTORY.key(self.bus.namespace), f"refused: {exc}")

    async def _say(self, request: SayRequest) -> None:
        self.log.info("saying: %s", request.text)
        await self.offload(self.speech.publish, self.interfaces.new(STRING, data=request.text), lane=_ROS_LANE)

    async def _on_stop(self, request: StopRequest) -> None:
        dropped = 0
        while not self.commands.empty():
            self.commands.get_nowait()
            dropped += 1
        self.log.info("stop asked (%s): %d queued commands dropped", request.reason or "no reason given", dropped)
        if self.performing is not None:
            self.stop_asked = True  # the motion holds the arm and ends at its next target
        else:
            await self._send_hold()  # the arm may still be on its way to the last target sent

    async def _perform(self, command: JointTrajectoryCommand) -> None:
        from cil.agents.ros2_body.core import JointTarget, joint_targets

        p = self.params
        start = dict(zip(self.latest.names, self.latest.positions, strict=True)) if self.latest else None
        plan = joint_targets(command, p.max_speed, p.min_speed, start=start)
        if plan.clamped:
            self.log.info("command %s: %d angles clamped to the NAO's limits", command.command_id, plan.clamped)
        poll_s, total = 1.0 / plan.rate_hz, len(plan.targets)
        self.performing, self.stop_asked = command.command_id, False
        try:
            way_in = JointTarget(plan.targets[0].names, plan.targets[0].angles, p.max_speed)
            await self.offload(self.angles.publish, self._joint_angles(way_in), lane=_ROS_LANE)
            why, sent = await self._arrive(command, way_in, poll_s), 0
            first_seq = self.seq
            self._mark(command, "begin", 0)
            if why is None:
                why, sent = await self._follow(command, plan.targets, poll_s)
            if why is None:  # the last row again at the cap: sent at the speed its step asked, it may crawl
                last = JointTarget(plan.targets[-1].names, plan.targets[-1].angles, p.max_speed)
                await self.offload(self.angles.publish, self._joint_angles(last), lane=_ROS_LANE)
                why = await self._arrive(command, last, poll_s)
            if why is not None:
                await self._stopped(command, why, f"{sent} of {total} targets")
        finally:
            self.performing, self.stop_asked = None, False
        self._mark(command, "end", self.seq - first_seq)

    async def _follow(self, command: JointTrajectoryCommand, targets: tuple[JointTarget, ...],
                      period: float) -> tuple[Stop | None, int]:
        """Send one target per period: why the motion must stop (None: it need not), and how many were sent."""
        loop = asyncio.get_running_loop()
        due = loop.time()
        for sent, target in enumerate(targets):
            if (why := self._why_stop(command)) is not None:
                return why, sent
            await self.offload(self.angles.publish, self._joint_angles(target), lane=_ROS_LANE)
            due += period
            await asyncio.sleep(max(0.0, due - loop.time()))
        return None, len(targets)

    async def _arrive(self, command: JointTrajectoryCommand, target: JointTarget, poll_s: float) -> Stop | None:
        """Wait until the measured arm is within ``arrive_tolerance`` of ``target``, or has stopped
        short of it (it moved less than ``settle_rad`` in ``settle_s``), for at most
        ``arrive_timeout_s`` (not at all before the robot was heard); why it must stop, if it must."""
        from cil.agents.ros2_body.core import off_target

        p = self.params
        loop = asyncio.get_running_loop()
        started = loop.time()
        seen: deque[tuple[float, np.ndarray]] = deque()
        while self.latest is not None and (off := off_target(self.latest, target)) > p.arrive_tolerance:
            if (why := self._why_stop(command)) is not None:
                return why
            now, here = loop.time(), np.asarray(self.latest.positions)
            seen.append((now, here))
            while seen[0][0] < now - p.settle_s:
                seen.popleft()
            if now - started >= p.settle_s and np.max(np.abs(here - seen[0][1])) < p.settle_rad:
                self.log.info("command %s: the arm stopped %.3f rad from its target", command.command_id, off)
                return None
            if now - started >= p.arrive_timeout_s:
                self.log.info("command %s: the arm is %.3f rad from its target after %.1f s; going on",
                              command.command_id, off, p.arrive_timeout_s)
                return None
            await asyncio.sleep(poll_s)
        return None

    async def _stopped(self, command: JointTrajectoryCommand, why: Stop, progress: str) -> None:
        """Hold the arm where it was last measured, and say why the motion stopped."""
        await self._send_hold()
        stopped = f"command {command.command_id} stopped after {progress}"
        if why == "asked":
            self.log.info("%s, as asked", stopped)
        else:
            key, reason = why
            self.bus.report_error(key, f"{reason}: {stopped}, arm held")

    def _why_stop(self, command: JointTrajectoryCommand) -> Stop | None:
        """Whether the motion must stop before its next target: ``"asked"``, or the key and reason
        to report, or None to go on.

        A person taking the arm (a teaching session begins) stops it too. The robot quiet: it was heard, and its joint states have stopped for ``robot_quiet_s``, so
        it may not be following and the motion must not go on blind (never heard: nothing to go by
        yet). The sender gone: nobody is there to follow the motion up, or to stop it."""
        if self.stop_asked:
            return "asked"
        if self.by_hand is not None:
            return Keys.JOINT_TRAJECTORY.key(self.bus.namespace), f"a person teaches by hand (session {self.by_hand})"
        if self.latest is not None and time.monotonic() - self.latest_at > self.params.robot_quiet_s:
            return (self.node.key(self.params.joint_states_topic, JOINT_STATE),
                    f"the robot's joint states stopped {time.monotonic() - self.latest_at:.2f} s ago")
        if command.sender in self.departed:
            return Keys.JOINT_TRAJECTORY.key(self.bus.namespace), f"its sender {command.sender} is gone"
        return None

    async def _send_hold(self) -> None:
        """Stop the arm where it was last measured (nothing to send before the robot was heard)."""
        from cil.agents.ros2_body.core import hold_target

        if self.latest is not None:
            target = hold_target(self.latest, self.params.max_speed)
            await self.offload(self.angles.publish, self._joint_angles(target), lane=_ROS_LANE)

    def _mark(self, command: JointTrajectoryCommand, phase: str, frames: int) -> None:
        self.bus.publish(Keys.MOTION, MotionStatus(command_id=command.command_id, phase=phase, stamp=self.stamp,
                                                   kind="commanded", by=command.by, frames=frames))

    def _joint_angles(self, target: JointTarget) -> Any:
        now = time.time_ns()
        stamp = self.interfaces.new("builtin_interfaces/msg/Time", sec=now // 1_000_000_000,
                                    nanosec=now % 1_000_000_000)
        header = self.interfaces.new("std_msgs/msg/Header", stamp=stamp, frame_id="")
        return self.interfaces.new(JOINT_ANGLES, header=header, joint_names=list(target.names),
                                   joint_angles=target.angles, speed=target.speed, relative=0)
