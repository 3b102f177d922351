"""Which lesson an agent teaches by: the file it is given, else the one its system serves.

A launched system gives every agent the same file (the config's ``[shared] lesson``). An agent
that joins later (``cil attach``) and a tool are not told: they ask the system's lesson agent
(``lesson``). Only a system that serves none (an agent started on its own, a test) falls back
to Table I, and says so.
"""

from __future__ import annotations

import logging
from pathlib import Path

from cil.behaviours.lesson import DEFAULT_LESSON_PATH, Lesson, load_lesson, lesson_problems
from cil.messages import Keys
from cil.runtime.bus import Bus, RequestError
from cil.runtime.checks import Problem
from cil.runtime.schemas import Empty

#: How long an agent without a lesson file waits for its system's lesson agent.
ASK_TIMEOUT_S = 3.0


def given_lesson_problems(path: Path | None) -> list[Problem]:
    """An agent's check of its ``lesson`` param: the file's problems; none to check when it will ask the bus."""
    return [] if path is None else lesson_problems(path)


async def lesson_in_force(bus: Bus, path: Path | None, log: logging.Logger, timeout_s: float = ASK_TIMEOUT_S) -> Lesson:
    """The lesson at ``path``; with none, the one the system serves; with none served, Table I."""
    if path is not None:
        return load_lesson(path)
    try:
        reply = await bus.request(Keys.LESSON, Empty(), timeout=timeout_s)
    except RequestError as exc:
        log.info("no lesson served on the bus (%s): teaching by Table I (%s)", exc, DEFAULT_LESSON_PATH)
        return load_lesson(DEFAULT_LESSON_PATH)
    log.info("teaching by the system's lesson %s", reply.source)
    return reply.lesson
