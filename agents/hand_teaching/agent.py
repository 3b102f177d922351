"""Hand-teaching agent: a person moves the robot's arm, and the robot finds the demonstrations itself.

Where the teacher agent plays gestures and marks them, a person of flesh guides the arm with its
stiffness off. This agent watches the robot's own senses for where each demonstration begins and
ends (``rule``: the arm's stillness between motions, or a held head button; love's caress is on
the head pad, so it triggers neither), and publishes the marks the teacher agent would
(``teacher/marks``, ``teacher/episodes``), so perception cuts and labels the demonstrations and the
memory learns them as ever. Which part of the lesson is under way is the operator's word on
``teacher/session`` (learn, test, done); outside a session nothing is marked. When the memory has
answered a demonstration, the robot says what it learned (or what it thinks a held-out one means):
a log line, ``body/cmd/say`` (the ROS 2 body speaks it on ``/speech``) and the Rerun view.
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from cil.agents.hand_teaching.core import HandLesson, utterance
from cil.behaviours.lesson import Lesson
from cil.behaviours.lesson_source import given_lesson_problems, lesson_in_force
from cil.messages import JointState, Keys, RecognitionScore, SayRequest, TactileEvent, TeachingSession
from cil.runtime.agent import Agent
from cil.runtime.checks import Problem
from cil.runtime.schemas import Delivery
from cil.signals.hand_demonstrations import Boundary, ButtonRule, StillnessParams, StillnessRule

_STILL = StillnessParams()


class HandTeachingParams(BaseModel):
    """The rule that finds demonstrations, its thresholds, and whether the robot speaks."""

    model_config = ConfigDict(extra="forbid")

    rule: Literal["stillness", "button"] = Field(
        default="stillness", description="stillness: a demonstration is the arm's motion between two stillnesses; "
        "button: the time a head button is held")
    button: Literal["front", "middle", "rear"] = Field(
        default="rear", description="the button held, for rule = 'button' (the caress must not press it: tell "
        "perception's caress_sensors)")
    move_speed: float = Field(default=_STILL.move_speed, gt=0, description="rad/s of the fastest joint: the arm moves")
    still_speed: float = Field(default=_STILL.still_speed, gt=0, description="rad/s: the arm is still")
    window_s: float = Field(default=_STILL.window_s, gt=0, le=5, description="speeds are measured over this long")
    still_s: float = Field(default=_STILL.still_s, gt=0, le=10, description="stillness this long ends a demonstration")
    min_duration_s: float = Field(default=_STILL.min_duration_s, ge=0, description="shorter motions are bumps")
    max_duration_s: float = Field(default=_STILL.max_duration_s, gt=0, le=600, description="a motion is cut here")
    say: bool = Field(default=True, description="say what was learned on body/cmd/say")
    lesson: Path | None = Field(
        default=None, description="the lesson file, or table1 (its concept names are what the robot says); "
        "default: the one the system serves. A launched system names it once, in its config's [shared]")

    @model_validator(mode="after")
    def _consistent(self) -> HandTeachingParams:
        self.stillness()  # its own checks (hysteresis, durations), named here
        return self

    def stillness(self) -> StillnessParams:
        return StillnessParams(move_speed=self.move_speed, still_speed=self.still_speed, window_s=self.window_s,
                               still_s=self.still_s, min_duration_s=self.min_duration_s,
                               max_duration_s=self.max_duration_s)


class HandTeachingAgent(Agent):
    Params = HandTeachingParams
    publishes = (Keys.DEMO_MARKS, Keys.EPISODES, Keys.SAY)
    subscribes = (Keys.JOINT_STATES, Keys.TACTILE, Keys.TEACHING_SESSION, Keys.SCORES)
    calls = (Keys.LESSON,)
    params: HandTeachingParams

    @classmethod
    def check(cls, params: HandTeachingParams) -> list[Problem]:
        return given_lesson_problems(params.lesson)

    async def setup(self) -> None:
        p = self.params
        self.viz: ModuleType | None = None
        if self.rerun is not None:
            from cil.agents.hand_teaching import viz

            self.viz = viz
        self.lesson: Lesson = await lesson_in_force(self.bus, p.lesson, self.log)
        self.hand = HandLesson()
        self.stillness = StillnessRule(p.stillness()) if p.rule == "stillness" else None
        self.button = ButtonRule(p.button) if p.rule == "button" else None
        self.taught: dict[str, bool] = {}  # demonstrations marked here, not yet answered: their learn flag
        self.stamp = 0.0  # the robot's clock: the latest joint state's
        self.bus.subscribe(Keys.TEACHING_SESSION, self._on_session)
        self.bus.subscribe(Keys.JOINT_STATES, self._on_joint_state, delivery=Delivery.LOSSLESS, depth=100_000)
        self.bus.subscribe(Keys.TACTILE, self._on_tactile)
        self.bus.subscribe(Keys.SCORES, self._on_score)

    async def _on_session(self, session: TeachingSession) -> None:
        for mark in self.hand.session(session):
            self.log.info("episode %s %s (%d demonstrations)", mark.episode, mark.phase, mark.demos)
            self.bus.publish(Keys.EPISODES, mark)
        self.log.info("session %s: %s", session.episode, session.phase)

    async def _on_joint_state(self, state: JointState) -> None:
        state.check()
        self.stamp = state.stamp
        if self.stillness is not None:
            self._mark(self.stillness.feed(state.stamp, state.positions))

    async def _on_tactile(self, event: TactileEvent) -> None:
        if self.button is not None:
            self._mark(self.button.feed(event.stamp, event.sensor, event.pressed))

    def _mark(self, boundaries: list[Boundary]) -> None:
        for boundary in boundaries:
            mark = self.hand.boundary(boundary)
            if mark is None:
                continue
            if mark.phase == "begin":
                self.taught[mark.demo_id] = mark.learn
            self.log.info("demonstration %s %s at %.2f", mark.demo_id, mark.phase, mark.stamp)
            self.bus.publish(Keys.DEMO_MARKS, mark)

    async def _on_score(self, score: RecognitionScore) -> None:
        learn = self.taught.pop(score.demo_id, None)
        if learn is None:
            return  # not one found here (or answered again: said once)
        text = utterance(score, learn, self._concept)
        self.log.info("%s: %s", score.demo_id, text)
        if self.viz is not None:
            self.observe(self.viz.log_said, self.rerun, self.stamp, score.demo_id, text)
        if self.params.say:
            self.bus.publish(Keys.SAY, SayRequest(text=text))

    def _concept(self, effect: str) -> str:
        """The concept an effect files under, by the lesson (the effect itself if it has none)."""
        try:
            return self.lesson.entry_for_effect(effect).name
        except KeyError:
            return effect
