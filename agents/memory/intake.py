"""The memory's intake: what its learner does next, in which order, and each demonstration once.

Marks and demonstrations travel on different keys, so their order on arrival is not guaranteed (a
replayed recording sends them back to back). The intake restores the order the teacher meant:

- A demonstration of an episode whose ``begin`` has not come waits for it (the agent times the
  wait, ``episode_begin_wait_s``; then it is learned as an unannounced episode's).
- An ``end`` waits until the episode's ``demos`` demonstrations have arrived (or the agent's
  ``episode_end_wait_s`` has passed), and everything that arrives after it, demonstrations of the
  next episode, its ``begin`` and requests answered in order with learning (jobs), waits behind it.
- Exactly once: a demonstration already processed (in the ledger) is answered again with its
  recorded score, never learned twice; a copy of one still waiting to be learned is dropped; a
  mark already processed is not done again.

Pure, as ``runtime.durable.Sequencer`` is: no Zenoh, no asyncio, no clock. The agent hands it each
arrival and each timeout and acts on the ``Step`` it returns; ``tests/test_memory_intake.py``
checks the rule without a bus.
"""

from __future__ import annotations

from collections import defaultdict, deque
from collections.abc import Container
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np

from cil.messages import DemonstrationEvent, EpisodeMark

Job = TypeVar("Job")  #: a request the agent answers in order with learning (an export, an import)


@dataclass(frozen=True)
class Demonstration:
    """A demonstration to recognise, and to learn when ``event.learn``."""

    event: DemonstrationEvent
    x: np.ndarray  #: its sequence, decoded and checked once on arrival


@dataclass(frozen=True)
class Mark:
    """An episode's begin (the memory starts afresh) or end (it regenerates and reports)."""

    mark: EpisodeMark


@dataclass
class Step(Generic[Job]):
    """What one event lets the agent do, in this order: queue ``work`` for the learner, answer
    ``repeat`` (a processed demonstration's id) with its recorded score, start the timeouts."""

    work: list[Demonstration | Mark | Job] = field(default_factory=list)
    repeat: str | None = None
    wait_begin: list[str] = field(default_factory=list)  #: episodes: call ``begin_overdue`` when it passes
    wait_end: list[EpisodeMark] = field(default_factory=list)  #: ends: call ``end_overdue`` when it passes


class Intake(Generic[Job]):
    """The reorder barrier and the exactly-once bookkeeping of the memory's learner.

    ``processed`` holds the ids of the demonstrations processed and ``marks`` the marks done
    (``<episode>:<phase>``): the agent's ledger, which it appends to as the learner goes.
    """

    def __init__(self, processed: Container[str], marks: Container[str], episode: str) -> None:
        self._processed = processed
        self._marks = marks
        self._queued: set[str] = set()  # accepted, not yet processed
        self._arrived: dict[str, set[str]] = defaultdict(set)  # per episode, the ids that arrived
        #: work waiting behind an episode end whose demonstrations are still on their way, and the
        #: episodes whose begin is among it (their demonstrations wait too)
        self._held: deque[Demonstration | Mark | Job] = deque()
        self._held_episodes: set[str] = set()
        self._overdue: set[str] = set()  # episodes whose end stopped waiting
        #: episodes whose begin arrived or that turned out not to announce one (the one the memory
        #: is in counts: restored mid-episode, its begin is done), and the demonstrations of others
        #: that wait a moment for their begin
        self._begun: set[str] = {episode}
        self._unbegun: dict[str, list[Demonstration]] = {}

    # ---- arrivals
    def demonstration(self, event: DemonstrationEvent, x: np.ndarray) -> Step[Job]:
        """A teacher's demonstration arrived (the robot's own motions are not the intake's)."""
        self._arrived[event.episode].add(event.demo_id)
        if event.demo_id in self._processed:
            step = self._release()  # it may be the last an episode end waited for
            step.repeat = event.demo_id
            return step
        if event.demo_id in self._queued:
            return Step()  # a second copy of one still waiting to be learned
        self._queued.add(event.demo_id)
        step: Step[Job] = Step()
        item = Demonstration(event, x)
        if event.episode in self._begun:
            self._queue(item, event.episode, step)
        else:  # its episode's begin may still be on its way (another key): wait for it a moment
            waiting = self._unbegun.setdefault(event.episode, [])
            if not waiting:
                step.wait_begin.append(event.episode)
            waiting.append(item)
        return self._release(step)

    def episode(self, mark: EpisodeMark) -> Step[Job]:
        """An episode's begin or end arrived."""
        self._begun.add(mark.episode)
        step: Step[Job] = Step()
        if f"{mark.episode}:{mark.phase}" not in self._marks:
            if not self._held and self._ready(mark):
                step.work.append(Mark(mark))
            else:
                self._held.append(Mark(mark))
                if mark.phase == "begin":
                    self._held_episodes.add(mark.episode)
                elif not self._ready(mark):
                    step.wait_end.append(mark)
        return self._flush_unbegun(mark.episode, step)

    def job(self, job: Job) -> Step[Job]:
        """A request to answer after everything that arrived before it."""
        if self._held:
            self._held.append(job)
            return Step()
        return Step([job])

    # ---- timeouts
    def begin_overdue(self, episode: str) -> Step[Job]:
        """No begin came for ``episode``: a teacher that does not announce episodes; learn into the memory."""
        self._begun.add(episode)
        return self._flush_unbegun(episode, Step())

    def missing(self, mark: EpisodeMark) -> int:
        """How many of the demonstrations an episode end announced have not arrived."""
        return max(0, mark.demos - len(self._arrived[mark.episode]))

    def end_overdue(self, mark: EpisodeMark) -> Step[Job]:
        """An end stopped waiting for its demonstrations: it goes ahead without them."""
        self._overdue.add(mark.episode)
        return self._release()

    # ---- the learner
    def processed(self, demo_id: str) -> None:
        """The learner recorded ``demo_id`` as processed (in the ledger): a copy is answered from there."""
        self._queued.discard(demo_id)

    # ---- the rule
    def _queue(self, item: Demonstration, episode: str, step: Step[Job]) -> None:
        if episode in self._held_episodes:
            self._held.append(item)  # its episode has not begun yet: the one before is still ending
        else:
            step.work.append(item)

    def _flush_unbegun(self, episode: str, step: Step[Job]) -> Step[Job]:
        for item in self._unbegun.pop(episode, []):
            self._queue(item, episode, step)
        return self._release(step)

    def _ready(self, mark: EpisodeMark) -> bool:
        if mark.phase == "begin":
            return True
        if self._unbegun.get(mark.episode):
            return False  # some of its demonstrations still wait for its begin
        return len(self._arrived[mark.episode]) >= mark.demos or mark.episode in self._overdue

    def _release(self, step: Step[Job] | None = None) -> Step[Job]:
        """Let held work go in order, up to the first episode end still waiting for demonstrations."""
        step = step if step is not None else Step()
        while self._held:
            head = self._held[0]
            if isinstance(head, Mark) and not self._ready(head.mark):
                break
            self._held.popleft()
            if isinstance(head, Mark) and head.mark.phase == "begin":
                self._held_episodes.discard(head.mark.episode)
            step.work.append(head)
        return step
