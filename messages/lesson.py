"""The lesson in force, as the system serves it to agents and tools that join it."""

from __future__ import annotations

from pydantic import Field

from cil.behaviours.lesson import Lesson
from cil.runtime.schemas import Message


class LessonReply(Message):
    """The lesson the system teaches: its file's name and its content, extends resolved."""

    source: str = Field(description="the lesson file the system was launched with")
    lesson: Lesson
