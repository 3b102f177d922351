"""Which demonstration a reaction answers: attribution by time, not by arrival order.

A reaction seen at stamp ``s`` (a face in the view, a touch on the head; stamped by the body's
clock, like the joint states) answers the latest demonstration that began at or before ``s``,
provided that demonstration had ended by ``s``. Everything else is discarded: a reaction to a
demonstration that was already published (it came too late), or one seen while no demonstration
had ended. Marks and reactions travel on different keys, so either may arrive first: evidence
waits until the end mark of the demonstration it may belong to arrives.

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


class EffectMatcher:
    """Feed it begin/end stamps and reactions; it says which demonstration each reaction answers.

    Every reaction that answers an open demonstration is reported; the caller weighs them
    (several views of one face) and closes the demonstration once it has decided.
    """

    def __init__(self, history: int = 64) -> None:
        self._demos: deque[_Demo] = deque(maxlen=history)  # by begin stamp
        self._evidence: list[tuple[float, str, float]] = []

    def begin(self, demo_id: DemoId, stamp: float) -> None:
        """A demonstration begins (again, if it was retried: the new attempt replaces the old)."""
        self._demos = deque((d for d in self._demos if d.demo_id != demo_id), maxlen=self._demos.maxlen)
        self._demos.append(_Demo(demo_id, float(stamp)))

    def end(self, demo_id: DemoId, stamp: float) -> list[Attribution]:
        demo = self._find(demo_id)
        demo.end = float(stamp)
        return self._match()

    def observe(self, stamp: float, effect: str, confidence: float) -> list[Attribution]:
        self._evidence.append((float(stamp), effect, confidence))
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

    def _answers(self, stamp: float) -> _Demo | None:
        """The latest demonstration begun at or before ``stamp``."""
        latest = None
        for demo in self._demos:
            if demo.begin <= stamp and (latest is None or demo.begin >= latest.begin):
                latest = demo
        return latest

    def _match(self) -> list[Attribution]:
        decided: list[Attribution] = []
        waiting = []
        for stamp, effect, confidence in self._evidence:
            demo = self._answers(stamp)
            if demo is None or demo.closed:
                continue  # nobody to answer, or too late: dropped
            if demo.end is None:
                waiting.append((stamp, effect, confidence))  # its end mark may still come
            elif demo.end <= stamp:
                decided.append(Attribution(demo.demo_id, effect, confidence))
            # stamp inside the demonstration (before its end): a reaction to something else
        self._evidence = waiting
        return decided
