"""The pure core of teaching by hand: sessions and boundaries to marks, scores to words.

A person moves the arm (``signals.hand_demonstrations`` finds where each demonstration begins
and ends); the operator says which part of the lesson is under way (``TeachingSession``). This
core turns both into what the teacher agent would have published (``EpisodeMark``, ``DemoMark``),
so perception and the memory work as they do with a simulated teacher, and turns the memory's
answer into what the robot says. Plain state, no I/O.

Everything goes by the robot's clock. The robot's senses reach the agents later than a word on
the bus (a joint state crosses the robot's network and the body first), and a boundary is known
only after it (a begin once the motion lasts, an end once the arm has stayed still), so a session
takes force when the joint stream reaches its stamp, and a demonstration belongs to the session
in force at its begin: the operator saying "test" just after the last lesson ended does not make
that lesson a question.

A demonstration's id is drawn from its episode's name and its ordinal in it
(``behaviours.ids.episode_demo_id``): the robot has no other name for what a person did, and whoever
keeps the ground truth (the scripted person, a person's notes) can name the n-th demonstration of
an episode the same way.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
from dataclasses import dataclass

from cil.behaviours.ids import episode_demo_id
from cil.messages import DemoMark, EpisodeMark, RecognitionScore, TeachingSession
from cil.signals.hand_demonstrations import Boundary


@dataclass(frozen=True)
class _InForce:
    stamp: float
    episode: str
    phase: str


class HandLesson:
    """What sessions and the demonstrations found during them mark on the bus.

    Outside a session (before the first, after ``done``) nothing is marked: the arm then moves by
    the robot's own commands (it shows what it learned), which are no demonstrations.
    """

    def __init__(self) -> None:
        self._queued: list[tuple[float, int, TeachingSession]] = []  # not yet reached by the stream
        self._said = 0  # sessions queued, to keep their order at equal stamps
        self._timeline: list[_InForce] = []  # sessions in force, by stamp
        self.demos: dict[str, int] = {}  # demonstrations marked per episode
        self._open: DemoMark | None = None  # the begin of a demonstration not yet ended
        self._ending: EpisodeMark | None = None  # an episode's end, waiting for its open demonstration
        self._ended: set[str] = set()  # episodes whose end was marked

    @property
    def by_hand(self) -> bool:
        """A person holds the arm (the session in force is learning or testing)."""
        return bool(self._timeline) and self._timeline[-1].phase != "done"

    def session(self, session: TeachingSession, now: float) -> None:
        """The operator's word, in force from its stamp (from ``now``, the stream's latest stamp,
        without one) once the stream reaches it (``advance``)."""
        stamp = now if session.stamp is None else session.stamp
        self._said += 1
        bisect.insort(self._queued, (stamp, self._said, session), key=lambda q: q[:2])

    def advance(self, stamp: float) -> list[EpisodeMark]:
        """The joint stream has reached ``stamp``: the sessions said for it take force, with the
        episode marks they make (a new episode begins, the one before ends first; ``done`` ends
        the episode once its open demonstration has; the same session again makes none)."""
        marks: list[EpisodeMark] = []
        while self._queued and self._queued[0][0] <= stamp:
            at, _, session = self._queued.pop(0)
            marks += self._take_force(at, session)
        return marks

    def _take_force(self, stamp: float, session: TeachingSession) -> list[EpisodeMark]:
        current = self._timeline[-1] if self._timeline else None
        if current is not None and (current.episode, current.phase) == (session.episode, session.phase):
            return []
        marks: list[EpisodeMark] = []
        if current is not None and current.episode != session.episode and current.phase != "done":
            marks += self._end(current.episode)
        self._timeline.append(_InForce(stamp, session.episode, session.phase))
        if session.phase == "done":
            marks += self._end(session.episode)
        elif session.episode not in self.demos:
            self.demos[session.episode] = 0
            marks.append(EpisodeMark(episode=session.episode, phase="begin", demos=0))
        return marks

    def _end(self, episode: str) -> list[EpisodeMark]:
        if episode not in self.demos or episode in self._ended:
            return []  # never begun here, or ended already
        mark = EpisodeMark(episode=episode, phase="end", demos=self.demos[episode])
        if self._open is not None and self._open.episode == episode:
            self._ending = mark  # marked once its last demonstration has ended
            return []
        self._ended.add(episode)
        return [mark]

    def _in_force(self, stamp: float) -> _InForce | None:
        k = bisect.bisect_right([f.stamp for f in self._timeline], stamp)
        return self._timeline[k - 1] if k else None

    def boundary(self, boundary: Boundary) -> tuple[DemoMark | None, list[EpisodeMark]]:
        """The mark of a demonstration's begin or end (None when it begins outside a learning or
        testing session, or ends without a marked begin), and the episode end it let through."""
        if boundary.phase == "begin":
            session = self._in_force(boundary.stamp)
            if session is None or session.phase == "done" or session.episode in self._ended:
                return None, []
            self.demos[session.episode] += 1
            self._open = DemoMark(demo_id=episode_demo_id(session.episode, self.demos[session.episode]),
                                  phase="begin", stamp=boundary.stamp, episode=session.episode,
                                  learn=session.phase == "learn")
            return self._open, []
        if self._open is None:
            return None, []
        begun, self._open = self._open, None
        ended: list[EpisodeMark] = []
        if self._ending is not None:
            ended, self._ending = [self._ending], None
            self._ended.add(ended[0].episode)
        return begun.model_copy(update={"phase": "end", "stamp": boundary.stamp}), ended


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
