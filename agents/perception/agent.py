"""Perception agent: cuts demonstrations out of the joint stream and finds the effect of each.

A demonstration is the teacher's begin/end marks (or, for the robot's own motion, the motor
command's span) applied to the joint stream by stamp, so it holds exactly the frames the body
measured. Then perception waits up to ``window_s`` for the effect: a face in the robot's view
recognised by Eigenfaces as a non-neutral expression, or a touch on the head tactile sensor
(love). It publishes one ``DemonstrationEvent`` per demonstration, with the effect, or with
effect ``None`` when nothing recognisable came: nothing is dropped silently.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Literal

from pydantic import BaseModel, ConfigDict, Field

from cil.agents.perception.effects import Attribution, EffectMatcher
from cil.agents.perception.enrolment import enrolment_problems, load_enrolment
from cil.behaviours.expressions import NEUTRAL
from cil.behaviours.lesson import load_lesson
from cil.behaviours.lesson_source import given_lesson_problems, lesson_in_force
from cil.runtime.checks import Problem
from cil.signals.segmenter import DemoSegmenter, Segment, SegmenterParams
from cil.runtime.agent import Agent
from cil.messages import CameraFrame, DemoMark, DemonstrationEvent, JointState, Keys, MotionStatus, TactileEvent
from cil.runtime.schemas import Delivery
from cil.runtime.wire import NDArray

if TYPE_CHECKING:  # OpenCV: imported with setup, not with the class
    from cil.agents.perception.expression import ExpressionRecogniser

class PerceptionParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    window_s: float = Field(default=5.0, gt=0, le=60, description="wait for the effect after a demonstration ends")
    min_confidence: float = Field(default=0.0, ge=0, le=1, description="weaker expression readings are ignored")
    votes: int = Field(default=2, ge=1, description="agreeing readings of the face that decide an effect; a "
                       "single misread view (Eigenfaces is ~99.7 % per frame) then cannot mislabel a demonstration")
    faces: Path | None = Field(
        default=None, description="a person's enrolled expressions (cil enrol's file, docs/ros2.md); default: "
        "learn the simulated third person's from a rendered gallery (gallery_seed, per_expression)")
    gallery_seed: int = Field(default=1000, description="seed of the Eigenfaces training gallery")
    per_expression: int = Field(default=150, ge=5, description="gallery faces per expression")
    n_components: int = Field(default=50, ge=1)
    lesson: Path | None = Field(
        default=None, description="the lesson file, or table1; default: the one the system serves (its lesson "
        "agent), else Table I. A launched system names it once, in its config's [shared]")
    tactile_effect: str | None = Field(default=None, description="the effect a touch on the head means; default: "
                                       "the lesson's caress concept's (love); none: touches are ignored")
    caress_sensors: list[Literal["front", "middle", "rear"]] = Field(
        default_factory=lambda: ["front", "middle", "rear"],
        description="head buttons whose touch is the caress; leave out one that marks demonstrations (a "
        "hand_teaching agent with rule = 'button')")
    history_frames: int = Field(default=2000, ge=10, description="joint states kept for late begin marks")
    max_image_pixels: int = Field(default=1280 * 960, ge=1, description="larger frames are refused")


@dataclass
class _Pending:
    """A demonstration between its begin and its published event."""

    demo_id: str
    source: str
    episode: str
    learn: bool
    segment: Segment | None = None
    effect: str | None = None
    confidence: float = 0.0
    votes: dict[str, int] = field(default_factory=dict)
    confidences: dict[str, list[float]] = field(default_factory=dict)
    decided: asyncio.Event = field(default_factory=asyncio.Event)
    segmented: asyncio.Event = field(default_factory=asyncio.Event)
    #: from its end mark: waits for its effect and last frames, then publishes it
    publishing: asyncio.Task | None = None


class PerceptionAgent(Agent):
    Params = PerceptionParams
    publishes = (Keys.DEMONSTRATIONS,)
    subscribes = (Keys.JOINT_STATES, Keys.DEMO_MARKS, Keys.MOTION, Keys.SCENE_VIEW, Keys.TACTILE)
    calls = (Keys.LESSON,)
    imports = ("cil.agents.perception.expression",)  # OpenCV: with setup, not with the class
    params: PerceptionParams

    @classmethod
    def check(cls, params: PerceptionParams) -> list[Problem]:
        problems = given_lesson_problems(params.lesson)
        if params.faces is not None and not problems:  # the lesson served on the bus is checked in setup
            needed = load_lesson(params.lesson).expressions if params.lesson is not None else ()
            problems = enrolment_problems(params.faces, needed)
        return problems

    async def setup(self) -> None:
        from cil.agents.perception.expression import ExpressionParams, ExpressionRecogniser

        p = self.params
        self.viz: ModuleType | None = None  # what shows perception in Rerun, in a run that logs
        if self.rerun is not None:
            from cil.agents.perception import viz

            self.viz = viz
        lesson = await lesson_in_force(self.bus, p.lesson, self.log)
        self.tactile_effect = p.tactile_effect or lesson.touch_effect
        if p.faces is None:
            self.expressions = await self.offload(ExpressionRecogniser.rendered, lesson.faces, ExpressionParams(
                seed=p.gallery_seed, per_expression=p.per_expression, n_components=p.n_components))
        else:
            self.expressions = await self.offload(self._enrolled, p.faces, lesson.expressions)
        self.segmenter = DemoSegmenter(SegmenterParams(history_frames=p.history_frames))
        self.pending: dict[str, _Pending] = {}
        self.matcher = EffectMatcher(p.window_s)
        self.joints: tuple[str, ...] = ()
        self.bus.subscribe(Keys.JOINT_STATES, self._on_joint_state, delivery=Delivery.LOSSLESS, depth=100_000)
        self.bus.subscribe(Keys.DEMO_MARKS, self._on_mark)
        self.bus.subscribe(Keys.MOTION, self._on_motion)
        self.bus.subscribe(Keys.SCENE_VIEW, self._on_view, delivery=Delivery.LOSSLESS, depth=256)
        self.bus.subscribe(Keys.TACTILE, self._on_tactile)

    @staticmethod
    def _enrolled(path: Path, needed: tuple[str, ...]) -> ExpressionRecogniser:
        """The recogniser of the person enrolled in ``path``, which must read every face of the lesson
        in force (the served one is known only now; ``check`` saw a given file's)."""
        from cil.agents.perception.detector import CropParams
        from cil.agents.perception.expression import ExpressionParams, ExpressionRecogniser

        if problems := enrolment_problems(path, needed):
            raise ValueError("\n".join(problem.describe("perception") for problem in problems))
        enrolment = load_enrolment(path)
        return ExpressionRecogniser(enrolment.classifier, ExpressionParams(crop=CropParams(size=enrolment.crop_size)))

    # ---- segmentation
    async def _on_joint_state(self, msg: JointState) -> None:
        msg.check()
        self.joints = msg.names
        for segment in self.segmenter.feed_joint_state(msg.stamp, msg.seq, msg.positions):
            self._segmented(segment)

    async def _on_mark(self, mark: DemoMark) -> None:
        self._bracket(mark.demo_id, mark.phase, mark.stamp, "teacher", mark.episode, mark.learn)

    async def _on_motion(self, msg: MotionStatus) -> None:
        if msg.by == "robot":  # the teacher's motions are bracketed by its own marks
            self._bracket(msg.command_id, msg.phase, msg.stamp, "self", "default", False)

    def _bracket(self, demo_id: str, phase: str, stamp: float, source: str, episode: str, learn: bool) -> None:
        if phase == "begin":
            if demo_id in self.pending:  # performed again (the teacher retried it): start over, only
                self.log.info("%s begins again", demo_id)  # this attempt is published
                self.segmenter.cancel(demo_id)
                if (earlier := self.pending[demo_id].publishing) is not None:
                    earlier.cancel()
            self.segmenter.begin(demo_id, stamp)
            self.matcher.begin(demo_id, stamp)
            self.pending[demo_id] = _Pending(demo_id, source, episode, learn)
            return
        if demo_id not in self.pending:
            raise ValueError(f"end of demonstration {demo_id!r} that never began")
        demo = self.pending[demo_id]
        if demo.publishing is not None:  # its end again (a replayed recording, a repeated mark)
            self.log.info("%s ends again", demo_id)
            return
        demo.publishing = asyncio.get_running_loop().create_task(self._publish_when_done(demo))
        if (segment := self.segmenter.end(demo_id, stamp)) is not None:
            self._segmented(segment)
        self._attribute(self.matcher.end(demo_id, stamp))

    def _segmented(self, segment: Segment) -> None:
        demo = self.pending[str(segment.demo_id)]
        demo.segment = segment
        demo.segmented.set()

    # ---- effects
    async def _on_view(self, frame: CameraFrame) -> None:
        if frame.image.width * frame.image.height > self.params.max_image_pixels:
            raise ValueError(f"frame {frame.image.width}x{frame.image.height} is over max_image_pixels "
                             f"({self.params.max_image_pixels})")
        bgr = frame.image.to_bgr()  # a corrupt frame is refused here, waited for or not
        if not self.pending:
            return  # nobody is waiting for a reaction
        expression, confidence = await self.offload(self.expressions.recognise_expression, bgr)
        self.log.debug("view %.2f: %s (%.2f)", frame.stamp, expression, confidence)
        if self.viz is not None:
            self.observe(self.viz.log_view, self.rerun, frame.stamp, bgr, expression, confidence)
        if expression in (None, NEUTRAL) or confidence < self.params.min_confidence:
            return
        self._attribute(self.matcher.observe(frame.stamp, expression, confidence))

    async def _on_tactile(self, event: TactileEvent) -> None:
        if event.pressed and self.tactile_effect is not None and event.sensor in self.params.caress_sensors:
            # a touch is unambiguous: it decides alone, also when it waits for the demonstration's end
            self._attribute(self.matcher.observe(event.stamp, self.tactile_effect, 1.0, weight=self.params.votes))

    def _attribute(self, attributions: list[Attribution]) -> None:
        """Tally readings per demonstration; ``votes`` agreeing ones decide its effect."""
        for a in attributions:
            demo = self.pending.get(str(a.demo_id))
            if demo is None or demo.decided.is_set():
                continue
            demo.votes[a.effect] = demo.votes.get(a.effect, 0) + a.weight
            demo.confidences.setdefault(a.effect, []).append(a.confidence)
            if demo.votes[a.effect] >= self.params.votes:
                demo.effect = a.effect
                demo.confidence = sum(demo.confidences[a.effect]) / len(demo.confidences[a.effect])
                demo.decided.set()
                self.matcher.close(a.demo_id)

    async def _publish_when_done(self, demo: _Pending) -> None:
        """After the end mark: wait for the effect (or the window), and for the last frames."""
        try:
            await asyncio.wait_for(demo.decided.wait(), self.params.window_s)
        except TimeoutError:  # no effect (or no agreement): published as unknown
            demo.decided.set()
            self.matcher.close(demo.demo_id)
        try:  # the frame stamped at the end completes the segment; if the stream stopped short
            await asyncio.wait_for(demo.segmented.wait(), self.params.window_s)
        except TimeoutError:  # of it, publish what arrived rather than lose the demonstration
            for segment in self.segmenter.flush():
                self._segmented(segment)
        del self.pending[demo.demo_id]
        seg = demo.segment
        assert seg is not None
        self.log.info("%s (%s): %d frames, effect %s, readings %s", demo.demo_id, demo.source, len(seg.frames),
                      demo.effect, demo.votes or "none")
        if self.viz is not None:
            self.observe(self.viz.log_demonstration, self.rerun, seg.end_stamp, demo.demo_id, demo.effect, demo.confidence,
                         len(seg.frames))
        self.bus.publish(Keys.DEMONSTRATIONS, DemonstrationEvent(
            demo_id=demo.demo_id, source=demo.source, episode=demo.episode, learn=demo.learn,
            sequence=NDArray.from_numpy(seg.frames), joints=self.joints, effect=demo.effect,
            confidence=demo.confidence, stamp_begin=seg.begin_stamp, stamp_end=seg.end_stamp))
