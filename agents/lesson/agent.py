"""Lesson agent: answers ``lesson`` with the lesson the system was launched with.

An agent attached later (``cil attach``), the fleet's tools and ``cil transfer`` ask it instead
of being told which file the system uses; each agent of a launched system gets the same file
from the config's ``[shared] lesson``. The lesson is read and checked once, at start.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from cil.behaviours.lesson import DEFAULT_LESSON_PATH, lesson_problems, load_lesson
from cil.messages import Keys, LessonReply
from cil.runtime.agent import Agent
from cil.runtime.checks import Problem
from cil.runtime.schemas import Empty


class LessonParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    lesson: Path = Field(default=DEFAULT_LESSON_PATH, description="the lesson file to serve (default Table I; set "
                         "once for the system in the config's [shared])")


class LessonAgent(Agent):
    Params = LessonParams
    serves = (Keys.LESSON,)
    params: LessonParams

    @classmethod
    def check(cls, params: LessonParams) -> list[Problem]:
        return lesson_problems(params.lesson)

    async def setup(self) -> None:
        self.reply = LessonReply(source=str(self.params.lesson), lesson=load_lesson(self.params.lesson))
        self.bus.serve(Keys.LESSON, self._answer)

    async def _answer(self, _: Empty) -> LessonReply:
        return self.reply
