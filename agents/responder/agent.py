"""Third agent: watches the robot's arm, recognises the action, reacts as Table I says.

It segments the body's motions by their begin/end status (the teacher's demonstrations and the
robot's own motions alike: it is told nothing), names the action with its own gesture templates
(DTW over hand paths, ``action_recognizer``), and reacts: a facial expression the robot sees in
its view, or a caress on the robot's head tactile sensor. It never reads the robot's memory nor
the teacher's evaluation key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from signals.segmenter import DemoSegmenter, Segment, SegmenterParams
from agents.responder.action_recognizer import ActionRecogniser, ActionRecognitionParams
from sim.faces import render_view
from agents.responder.reactions import ReactionErrors, Reactor
from behaviours.concepts import DEFAULT_TABLE_PATH, load_concept_table
from runtime.agent import Agent
from runtime.schemas import CameraFrame, Delivery, JointState, Keys, MotionStatus, Reaction, TouchRequest
from runtime.wire import Image


class ResponderParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    concept_table: Path = DEFAULT_TABLE_PATH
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


class ResponderAgent(Agent):
    Params = ResponderParams
    publishes = (Keys.TOUCH, Keys.SCENE_VIEW, Keys.REACTIONS)
    subscribes = (Keys.JOINT_STATES, Keys.MOTION)
    params: ResponderParams

    async def setup(self) -> None:
        p = self.params
        table = load_concept_table(p.concept_table)
        self.recogniser = await self.offload(ActionRecogniser.build, ActionRecognitionParams(
            seed=p.template_seed, templates_per_action=p.templates_per_action), table.actions)
        self.reactor = Reactor(table, ReactionErrors(p.error_rate, p.missing_share, p.error_seed))
        self.segmenter = DemoSegmenter(SegmenterParams(history_frames=p.history_frames))
        self.reactions = 0
        self.bus.subscribe(Keys.JOINT_STATES, self._on_joint_state, delivery=Delivery.LOSSLESS, depth=100_000)
        self.bus.subscribe(Keys.MOTION, self._on_motion)

    async def _on_joint_state(self, msg: JointState) -> None:
        msg.check()
        for segment in self.segmenter.feed_joint_state(msg.stamp, msg.seq, msg.positions):
            await self._react(segment)

    async def _on_motion(self, msg: MotionStatus) -> None:
        if msg.phase == "begin":
            self.segmenter.cancel(msg.command_id)  # a motion performed again starts over
            self.segmenter.begin(msg.command_id, msg.stamp)
        elif (segment := self.segmenter.end(msg.command_id, msg.stamp)) is not None:
            await self._react(segment)

    async def _react(self, segment: Segment) -> None:
        motion_id = str(segment.demo_id)
        action, confidence = await self.offload(self.recogniser.recognise, segment.frames)
        reaction = self.reactor.react(action)
        self.log.debug("%s looks like %s (%.2f): %s", motion_id, action, confidence, reaction)
        if reaction is None:
            kind, expression = "none", "neutral"
        else:
            kind, expression = reaction[0], reaction[1] or "neutral"
        if kind == "caress":
            self.bus.publish(Keys.TOUCH, TouchRequest(duration_s=self.params.caress_s))
        else:
            for frame in await self.offload(self._render, expression):
                self.bus.publish(Keys.SCENE_VIEW, CameraFrame(stamp=segment.end_stamp, source="responder/face",
                                                              image=Image.from_bgr(frame)))
        self.bus.publish(Keys.REACTIONS, Reaction(motion_id=motion_id, kind=kind, expression=expression))

    def _render(self, expression: str) -> list[np.ndarray]:
        p = self.params
        self.reactions += 1
        rng = np.random.default_rng([p.face_seed, self.reactions])
        return [render_view(expression, rng, (p.view_width, p.view_height))[0] for _ in range(p.frames_per_reaction)]
