"""Which demonstration a reaction answers: attribution by time, not by arrival order.

A reaction seen at stamp ``s`` (a face in the view, a touch on the head; stamped with the time
it was captured on the body's clock, like the joint states) answers the demonstration whose end
most recently precedes it, provided that end is at most ``window_s`` before ``s``: the third
agent reacts after a human's delay, when the robot may already be busy with something else, so
a robot with a real camera can only go by when it saw what. Everything else is discarded: a
reaction to a demonstration that was already published (it came too late), one further than
``window_s`` from any end, or one seen before any demonstration had ended. Marks and reactions
travel on different keys, so either may arrive first: evidence waits while a demonstration
that began before it has not reported its end (that end may precede the evidence).

Without this, one late reaction (a loaded machine, a slow third agent) shifts every later
effect by one demonstration. Pure state machine: no clock, no I/O.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Hashable
from dataclasses import dataclass

DemoId = Hashable


@dataclass
class _Demo:
    demo_id: DemoId
    begin: float
    end: float | None = None
    closed: bool = False  # published: no more effects for it


@dataclass(frozen=True)
class Attribution:
    demo_id: DemoId
    effect: str
    confidence: float
    #: how many readings it counts for (a touch decides alone), kept while it waits for an end
    weight: int = 1


class EffectMatcher:
    """Feed it begin/end stamps and reactions; it says which demonstration each reaction answers.

    Every reaction that answers an open demonstration is reported; the caller weighs them
    (several views of one face) and closes the demonstration once it has decided.
    """

    def __init__(self, window_s: float, history: int = 64) -> None:
        if window_s <= 0:
            raise ValueError(f"window_s must be > 0, got {window_s}")
        self.window_s = float(window_s)
        self._demos: deque[_Demo] = deque(maxlen=history)  # by begin stamp
        self._evidence: list[tuple[float, str, float, int]] = []

    def begin(self, demo_id: DemoId, stamp: float) -> None:
        """A demonstration begins (again, if it was retried: the new attempt replaces the old)."""
        self._demos = deque((d for d in self._demos if d.demo_id != demo_id), maxlen=self._demos.maxlen)
        self._demos.append(_Demo(demo_id, float(stamp)))

    def end(self, demo_id: DemoId, stamp: float) -> list[Attribution]:
        demo = self._find(demo_id)
        demo.end = float(stamp)
        return self._match()

    def observe(self, stamp: float, effect: str, confidence: float, weight: int = 1) -> list[Attribution]:
        self._evidence.append((float(stamp), effect, confidence, weight))
        return self._match()

    def close(self, demo_id: DemoId) -> None:
        """The demonstration is decided (or its window ran out): later reactions to it are dropped."""
        self._find(demo_id).closed = True
        self._match()

    def _find(self, demo_id: DemoId) -> _Demo:
        for demo in self._demos:
            if demo.demo_id == demo_id:
                return demo
        raise ValueError(f"demonstration {demo_id!r} never began")

    def _owner(self, stamp: float) -> _Demo | None:
        """The demonstration whose end latest precedes ``stamp``, if within the window."""
        ended = [d for d in self._demos if d.end is not None and d.end <= stamp]
        owner = max(ended, key=lambda d: d.end, default=None)
        return owner if owner is not None and stamp - owner.end <= self.window_s else None

    def _end_pending(self, stamp: float) -> bool:
        """Whether the last demonstration begun by ``stamp`` has yet to report its end (the
        body performs one motion at a time, so only that end can still fall before it)."""
        begun = [d for d in self._demos if d.begin <= stamp]
        return bool(begun) and max(begun, key=lambda d: d.begin).end is None

    def _match(self) -> list[Attribution]:
        decided: list[Attribution] = []
        waiting = []
        for stamp, effect, confidence, weight in self._evidence:
            if self._end_pending(stamp):
                waiting.append((stamp, effect, confidence, weight))
            elif (demo := self._owner(stamp)) is not None and not demo.closed:
                decided.append(Attribution(demo.demo_id, effect, confidence, weight))
            # else: nobody to answer, too late, or out of every window: dropped
        self._evidence = waiting
        return decided
