"""How the third agent reacts to an action it recognised: the lesson's, optionally with mistakes.

A face-response concept shows its expression ("face", "angry"); the Love concept caresses the
robot's head ("caress", None). Real people sometimes react wrongly or not at all; `Reactor`
can imitate that with a seeded error rate (off by default) so the robot's learning can be
tested against an unreliable teacher's audience.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cil.behaviours.lesson import Lesson

#: ("face", expression) or ("caress", None).
Reaction = tuple[str, str | None]


def reaction_for(action: str, lesson: Lesson) -> Reaction:
    """The reaction the lesson prescribes for `action` (KeyError naming it if unknown)."""
    entry = lesson.entry_for_action(action)
    return ("face", entry.effect) if entry.response == "face" else ("caress", None)


def all_reactions(lesson: Lesson) -> tuple[Reaction, ...]:
    """Every distinct reaction the lesson can prescribe, in lesson order."""
    return tuple(dict.fromkeys(reaction_for(entry.actions[0], lesson) for entry in lesson.concept))


@dataclass(frozen=True)
class ReactionErrors:
    """Unreliable reactions: with probability `error_rate` the reaction is not Table I's.

    A faulty reaction is missing (None) with probability `missing_share`, otherwise one of the
    lesson's other reactions, uniformly.
    """

    error_rate: float = 0.0
    missing_share: float = 0.5
    seed: int = 3000

    def __post_init__(self) -> None:
        for name in ("error_rate", "missing_share"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")


class Reactor:
    """Table I reactions with optional seeded mistakes; one instance per third agent."""

    def __init__(self, lesson: Lesson, errors: ReactionErrors = ReactionErrors()) -> None:
        self.lesson = lesson
        self.errors = errors
        self._choices = all_reactions(lesson)
        self._rng = np.random.default_rng(errors.seed)

    def react(self, action: str) -> Reaction | None:
        """The reaction to `action`; None when the third agent (erroneously) does not react."""
        correct = reaction_for(action, self.lesson)
        if self.errors.error_rate == 0.0 or self._rng.random() >= self.errors.error_rate:
            return correct
        if self._rng.random() < self.errors.missing_share:
            return None
        others = [r for r in self._choices if r != correct]
        return others[int(self._rng.integers(len(others)))]
