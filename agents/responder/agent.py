"""Third agent: watches the robot's arm, recognises the action, reacts as Table I says.

It segments the body's motions by their begin/end status (the teacher's demonstrations and the
robot's own motions alike: it is told nothing), names the action with its own gesture templates
(DTW over hand paths, ``sim.action_recognition``), and reacts: a facial expression the robot sees in
its view, or a caress on the robot's head tactile sensor. It never reads the robot's memory nor
the teacher's evaluation key.

It reacts with a human's timing: after a delay drawn per reaction (``delay_s``), and every face
frame it shows carries the time it was captured on the body's clock, which it knows only from
what it sees (the latest joint state or motion stamp, plus the wall time elapsed since), never
the stamp of the motion it answers. So the robot must attribute reactions by time, as it would
with a real camera.
"""

from __future__ import annotations

import asyncio
import functools
import time
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from cil.signals.segmenter import DemoSegmenter, Segment, SegmenterParams
from cil.sim.action_recognition import ActionRecogniser, ActionRecognitionParams
from cil.agents.responder.reactions import ReactionErrors, Reactor
from cil.behaviours.lesson_source import given_lesson_problems, lesson_in_force
from cil.runtime.agent import Agent
from cil.runtime.checks import Problem
from cil.messages import CameraFrame, JointState, Keys, MotionStatus, Reaction, TouchRequest
from cil.runtime.schemas import Delivery
from cil.runtime.wire import Image


class ResponderParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    lesson: Path | None = Field(
        default=None, description="the lesson file, or table1; default: the one the system serves (its lesson "
        "agent), else Table I. A launched system names it once, in its config's [shared]")
    template_seed: int = Field(default=2000, description="seed of its own gesture templates")
    templates_per_action: int = Field(default=3, ge=1)
    error_rate: float = Field(default=0.0, ge=0, le=1, description="probability of a wrong or missing reaction")
    missing_share: float = Field(default=0.5, ge=0, le=1, description="share of the errors that are no reaction")
    error_seed: int = 3000
    face_seed: int = Field(default=4000, description="seed of the rendered faces (identity, pose, light)")
    view_width: int = Field(default=160, ge=64, le=640)
    view_height: int = Field(default=120, ge=48, le=480)
    frames_per_reaction: int = Field(default=4, ge=1, le=30, description="views of the face after an action")
    caress_s: float = Field(default=1.6, gt=0, le=10, description="how long a caress lasts")
    history_frames: int = Field(default=2000, ge=10)
    delay_s: tuple[float, float] = Field(
        default=(0.3, 1.2), description="a reaction comes after a delay drawn uniformly from [low, high] s, "
        "per reaction; (0, 0) reacts at once")
    delay_seed: int = Field(default=5000, description="seed of the reaction delays")

    @field_validator("delay_s")
    @classmethod
    def _delay_range(cls, value: tuple[float, float]) -> tuple[float, float]:
        low, high = value
        if not 0 <= low <= high <= 60:
            raise ValueError(f"delay_s must be [low, high] with 0 <= low <= high <= 60 s, got {list(value)}")
        return value


class ResponderAgent(Agent):
    Params = ResponderParams
    publishes = (Keys.TOUCH, Keys.SCENE_VIEW, Keys.REACTIONS)
    subscribes = (Keys.JOINT_STATES, Keys.MOTION)
    calls = (Keys.LESSON,)
    imports = ("cil.sim.faces",)  # OpenCV: with setup, not with the class
    params: ResponderParams

    @classmethod
    def check(cls, params: ResponderParams) -> list[Problem]:
        return given_lesson_problems(params.lesson)

    async def setup(self) -> None:
        from cil.sim.faces import render_view

        p = self.params
        self.lesson = lesson = await lesson_in_force(self.bus, p.lesson, self.log)
        #: one view of the person showing an expression, drawn from a generator
        self.render_view = functools.partial(render_view, size=(p.view_width, p.view_height))
        self.recogniser = await self.offload(
            ActionRecogniser.build, lesson.gestures_by_action,
            ActionRecognitionParams(seed=p.template_seed, templates_per_action=p.templates_per_action), lesson.variation)
        self.reactor = Reactor(lesson, ReactionErrors(p.error_rate, p.missing_share, p.error_seed))
        self.segmenter = DemoSegmenter(SegmenterParams(history_frames=p.history_frames))
        self.reactions = 0
        self.delays = np.random.default_rng(p.delay_seed)
        self.clock: tuple[float, float] | None = None  # (latest body stamp seen, monotonic time it came)
        self.pending: set[asyncio.Task] = set()  # reactions waiting out their delay
        self.bus.subscribe(Keys.JOINT_STATES, self._on_joint_state, delivery=Delivery.LOSSLESS, depth=100_000)
        self.bus.subscribe(Keys.MOTION, self._on_motion)

    async def teardown(self) -> None:
        for task in self.pending:
            task.cancel()

    def _saw(self, stamp: float) -> None:
        if self.clock is None or stamp >= self.clock[0]:
            self.clock = (stamp, time.monotonic())

    def body_time(self) -> float:
        """Now on the body's clock, as far as this agent can tell."""
        stamp, seen = self.clock if self.clock is not None else (0.0, time.monotonic())
        return stamp + time.monotonic() - seen

    async def _on_joint_state(self, msg: JointState) -> None:
        msg.check()
        self._saw(msg.stamp)
        for segment in self.segmenter.feed_joint_state(msg.stamp, msg.seq, msg.positions):
            await self._react(segment)

    async def _on_motion(self, msg: MotionStatus) -> None:
        self._saw(msg.stamp)
        if msg.phase == "begin":
            self.segmenter.cancel(msg.command_id)  # a motion performed again starts over
            self.segmenter.begin(msg.command_id, msg.stamp)
        elif (segment := self.segmenter.end(msg.command_id, msg.stamp)) is not None:
            await self._react(segment)

    async def _react(self, segment: Segment) -> None:
        """Name the action and decide the reaction now (in motion order: seeded draws stay
        reproducible); show it after the delay, without holding up the joint stream."""
        motion_id = str(segment.demo_id)
        action, confidence = await self.offload(self.recogniser.recognise, segment.frames)
        reaction = self.reactor.react(action)
        delay = float(self.delays.uniform(*self.params.delay_s))
        self.log.debug("%s looks like %s (%.2f): %s in %.2f s", motion_id, action, confidence, reaction, delay)
        kind, expression = ("none", "neutral") if reaction is None else (reaction[0], reaction[1] or "neutral")
        if kind != "caress":
            self.reactions += 1  # each face shown is a new view of the person: its own seed
        task = asyncio.get_running_loop().create_task(self._show(motion_id, kind, expression, self.reactions, delay))
        self.pending.add(task)
        task.add_done_callback(self.pending.discard)

    async def _show(self, motion_id: str, kind: str, expression: str, view: int, delay: float) -> None:
        start = time.monotonic()
        frames = [] if kind == "caress" else await self.offload(self._render, expression, view)
        await asyncio.sleep(max(0.0, start + delay - time.monotonic()))
        if kind == "caress":
            self.bus.publish(Keys.TOUCH, TouchRequest(duration_s=self.params.caress_s))
        for frame in frames:
            self.bus.publish(Keys.SCENE_VIEW, CameraFrame(stamp=self.body_time(), source="responder/face",
                                                          image=Image.from_bgr(frame)))
        self.bus.publish(Keys.REACTIONS, Reaction(motion_id=motion_id, kind=kind, expression=expression))

    def _render(self, expression: str, view: int) -> list[np.ndarray]:
        """The frames of one reaction, drawn while the delay runs."""
        p = self.params
        rng = np.random.default_rng([p.face_seed, view])
        shape = self.lesson.face_shape(expression)
        return [self.render_view(shape, rng)[0] for _ in range(p.frames_per_reaction)]
