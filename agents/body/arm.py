"""Who guides the robot's arm: one teacher at a time, the others waiting in turn.

Two teachers guiding one arm at once interleave their lessons: the body performs them one after
the other, but the third agent's reaction to one lands in the other's window, and perception files
it under the wrong demonstration (an attached second teacher took a live run from 100 % to
66.7-70.4 %). So the body, which owns the arm, lends it: a teacher takes it before a lesson and
gives it back once the lesson is perceived (``body/arm``). A teacher that asks while another holds
it waits its turn; when the arm comes back it goes to the first in line, so two teachers alternate
lesson by lesson rather than one starving the other.

A waiter asks again while it waits; one that stopped asking for ``patience_s`` has given up and
loses its turn. A holder or waiter whose agent is gone (its liveliness token) loses the arm or its
turn at once. Pure: the body's agent feeds it requests, presence and the clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Turn:
    """The answer to one request: whether the asker holds the arm, who does, who waits."""

    granted: bool
    holder: str | None
    waiting: tuple[str, ...]


@dataclass
class Arm:
    patience_s: float = 2.0  #: a waiter that has not asked for this long has given up
    holder: str | None = None
    _waiting: dict[str, float] = field(default_factory=dict)  # who waits -> when it last asked, in turn order

    def take(self, who: str, now: float) -> Turn:
        """``who`` asks for the arm: granted when it holds it, or when it is free and ``who`` is
        first in line; else ``who`` waits (its place kept while it keeps asking)."""
        self._waiting = {name: asked for name, asked in self._waiting.items() if now - asked <= self.patience_s}
        if self.holder is None and next(iter(self._waiting), who) == who:
            self.holder = who
            self._waiting.pop(who, None)
        elif self.holder != who:
            self._waiting[who] = now  # a dict keeps its insertion order: its place in line
        return self.turn(who)

    def give_back(self, who: str) -> Turn:
        """``who`` is done with the arm (nothing happens unless it holds it)."""
        if self.holder == who:
            self.holder = None
        return self.turn(who)

    def gone(self, who: str) -> None:
        """``who``'s agent is gone: it neither holds the arm nor waits for it."""
        self.give_back(who)
        self._waiting.pop(who, None)

    def turn(self, who: str) -> Turn:
        return Turn(granted=self.holder == who, holder=self.holder, waiting=tuple(self._waiting))
