"""Demonstrations read by any reader, made into one ``DemoDataset``: the one place where a
demonstration's concept comes from its effect."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from cil.behaviours.dataset import DemoDataset

#: The concept a demonstration of an effect belongs to (a lesson's), raising
#: KeyError for an effect it does not know.
ConceptOfEffect = Callable[[str], str]


def concept_for(effect: str, concept_of_effect: ConceptOfEffect | None) -> str:
    """The concept of ``effect``: what ``concept_of_effect`` says, else the effect itself (a user's
    recordings may bring effects no table names; each is then a concept of its own)."""
    if concept_of_effect is None:
        return effect
    try:
        return concept_of_effect(effect)
    except KeyError:
        return effect


def rate_of_steps(steps: np.ndarray) -> float:
    """The sampling rate of time steps (s), from their median: to nine significant digits, so the
    floating-point steps of 50 Hz timestamps give 50.0, not 49.99999999999996."""
    return float(f"{1.0 / float(np.median(steps)):.9g}")


def assemble(sequences: Sequence[np.ndarray], effects: Sequence[str], actions: Sequence[str], rate_hz: float,
             joints: Sequence[str], concept_of_effect: ConceptOfEffect | None = None) -> DemoDataset:
    """A dataset of the demonstrations a reader found (seed 0: nothing was drawn to record them)."""
    return DemoDataset(sequences=tuple(np.asarray(s, dtype=np.float64) for s in sequences), action=tuple(actions),
                       concept=tuple(concept_for(e, concept_of_effect) for e in effects), effect=tuple(effects),
                       rate_hz=float(rate_hz), seed=0, joints=tuple(joints))
