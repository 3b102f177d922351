"""Regeneration of a motion from one HMM (section III-B, "reproduce the concepts").

A deterministic expected-duration walk over the state means (Kulic et al.'s later work):
each visited state holds its mean for its expected stay 1/(1 - a_ii), the walk follows the
most probable next state, the staircase is smoothed with a Gaussian kernel, and the result
is clipped to the range the HMM's member demonstrations actually covered, so the robot is
never sent where no teacher moved its arm.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cil.agents.memory._model import GaussianHmm


def _state_walk(model: GaussianHmm) -> list[int]:
    """Most probable start, then the most probable other state, until a state repeats."""
    state, walk = int(np.argmax(model.startprob)), []
    while state not in walk:
        walk.append(state)
        leave = model.transmat[state].copy()
        leave[state] = 0.0
        if leave.sum() == 0:
            break
        state = int(np.argmax(leave))
    return walk


def _durations(model: GaussianHmm, walk: list[int], total: float) -> np.ndarray:
    """Expected stays, the last (absorbing) state taking what is left of the members' mean length."""
    stay = np.array([model.transmat[s, s] for s in walk])
    with np.errstate(divide="ignore"):
        expected = np.where(stay < 1.0, 1.0 / (1.0 - stay), np.inf)
    finite = np.isfinite(expected)
    expected[~finite] = max(1.0, total - expected[finite].sum())
    return np.maximum(1, np.rint(expected)).astype(int)


def _smooth(y: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0 or len(y) < 2:
        return y
    radius = int(np.ceil(3 * sigma))
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    kernel /= kernel.sum()
    padded = np.pad(y, ((radius, radius), (0, 0)), mode="edge")
    return np.stack([np.convolve(padded[:, k], kernel, mode="valid") for k in range(y.shape[1])], axis=1)


def generate_motion(model: GaussianHmm, members: Sequence[np.ndarray], smoothing: float) -> np.ndarray:
    """A smooth (T', D) motion from ``model``; ``smoothing`` is the kernel width in mean state stays."""
    walk = _state_walk(model)
    durations = _durations(model, walk, float(np.mean([len(m) for m in members])))
    staircase = np.repeat(model.means[walk], durations, axis=0)
    smooth = _smooth(staircase, smoothing * float(durations.mean()))
    frames = np.concatenate(members)
    return np.clip(smooth, frames.min(axis=0), frames.max(axis=0))
