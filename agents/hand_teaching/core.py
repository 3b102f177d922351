"""The pure core of teaching by hand: sessions and boundaries to marks, scores to words.

A person moves the arm (``signals.hand_demonstrations`` finds where each demonstration begins
and ends); the operator says which part of the lesson is under way (``TeachingSession``). This
core turns both into what the teacher agent would have published (``EpisodeMark``, ``DemoMark``),
so perception and the memory work as they do with a simulated teacher, and turns the memory's
answer into what the robot says. Plain state, no I/O.

A demonstration's id is drawn from its episode's name and its ordinal in it
(``behaviours.ids.episode_demo_id``): the robot has no other name for what a person did, and whoever
keeps the ground truth (the scripted person, a person's notes) can name the n-th demonstration of
an episode the same way.
"""

from __future__ import annotations

from collections.abc import Callable

from cil.behaviours.ids import episode_demo_id
from cil.messages import DemoMark, EpisodeMark, RecognitionScore, TeachingSession
from cil.signals.hand_demonstrations import Boundary


class HandLesson:
    """What a session and the demonstrations found during it mark on the bus.

    Outside a session (before the first, after ``done``) nothing is marked: the arm then moves by
    the robot's own commands (it shows what it learned), which are no demonstrations.
    """

    def __init__(self) -> None:
        self.episode: str | None = None
        self.phase: str = "done"
        self.demos = 0  # demonstrations marked in the episode
        self._open: DemoMark | None = None  # the begin of a demonstration not yet ended

    @property
    def by_hand(self) -> bool:
        """A person holds the arm (a session is learning or testing)."""
        return self.phase != "done"

    def session(self, session: TeachingSession) -> list[EpisodeMark]:
        """The episode marks a session's change makes: a new episode begins (the one before ends
        first), ``done`` ends the episode; the same session again (a durable key's replay) makes none."""
        marks: list[EpisodeMark] = []
        if session.episode == self.episode and session.phase == self.phase:
            return marks
        if session.episode != self.episode:
            if self.episode is not None and self.by_hand:
                marks.append(EpisodeMark(episode=self.episode, phase="end", demos=self.demos))
            if session.phase == "done":  # ending an episode never begun here: nothing to end
                self.episode, self.phase = session.episode, "done"
                return marks
            self.episode, self.demos = session.episode, 0
            marks.append(EpisodeMark(episode=session.episode, phase="begin", demos=0))
        elif session.phase == "done":
            marks.append(EpisodeMark(episode=session.episode, phase="end", demos=self.demos))
        self.phase = session.phase
        return marks

    def boundary(self, boundary: Boundary) -> DemoMark | None:
        """The mark of a demonstration's begin or end, or None outside a session (and for an end
        whose begin was not marked). A demonstration begun in a session ends in it, with its learn flag."""
        if boundary.phase == "begin":
            if not self.by_hand or self.episode is None:
                return None
            self.demos += 1
            self._open = DemoMark(demo_id=episode_demo_id(self.episode, self.demos), phase="begin", stamp=boundary.stamp,
                                  episode=self.episode, learn=self.phase == "learn")
            return self._open
        if self._open is None:
            return None
        begun, self._open = self._open, None
        return begun.model_copy(update={"phase": "end", "stamp": boundary.stamp})


def utterance(score: RecognitionScore, learn: bool, concept_of_effect: Callable[[str], str]) -> str:
    """What the robot says of a demonstration once the memory has answered it: what it learned
    (``learn``: it was taught, not asked), or what it thinks a held-out one means."""
    if learn:
        if score.effect is None:
            return "I saw no reaction, so I did not learn that one."
        return f"I learned it: that means {concept_of_effect(score.effect)}."
    if score.predicted is None:
        return "I do not know that one yet."
    return f"I think that means {concept_of_effect(score.predicted)}."
