"""Synthetic 4-D arm gestures for developing and testing the memory without the simulator.

Each of Table I's nine actions is a distinct path through keyframe poses of the perceived
joints (RShoulderPitch, RShoulderRoll, RElbowYaw, RElbowRoll, rad), so two actions of one
concept are perceptually different motions. Every demonstration varies as a teacher's
would: duration +-25 %, amplitude about the rest pose +-15 %, a per-joint offset, a smooth
time warp and a small tremor, sampled at 50 Hz. Same seed, same dataset.
"""

from __future__ import annotations

import numpy as np

from cil.behaviours.lesson import Lesson, default_lesson
from cil.behaviours.dataset import DemoDataset

RATE_HZ = 50.0
REST = (1.4, -0.15, 1.2, 0.4)

#: Keyframe poses per action, visited at equally spaced phases, each starting and ending at rest.
KEYFRAMES: dict[str, tuple[tuple[float, float, float, float], ...]] = {
    "strike_right": (REST, (0.3, -1.1, 1.0, 0.9), (0.1, -1.2, 0.9, 1.3), (0.4, 0.1, 1.1, 0.2), (0.8, 0.2, 1.2, 0.3), REST),
    "strike_left": (REST, (0.4, 0.2, 1.4, 1.2), (0.2, 0.25, 1.6, 1.5), (0.3, -1.0, 1.3, 0.3), (0.9, -1.1, 1.2, 0.4), REST),
    "hit_head": (REST, (-0.5, -0.3, 1.5, 1.4), (-1.0, -0.2, 1.6, 1.5), (-0.6, -0.3, 1.5, 1.0), (-1.0, -0.2, 1.6, 1.5), REST),
    "hit_chest": (REST, (0.6, 0.2, 1.8, 1.5), (0.8, 0.3, 2.0, 1.2), (0.6, 0.2, 1.8, 1.5), (0.8, 0.3, 2.0, 1.2), REST),
    "fist_up_down": (REST, (-0.2, -0.4, 1.2, 1.0), (0.6, -0.4, 1.2, 1.0), (-0.2, -0.4, 1.2, 1.0), (0.6, -0.4, 1.2, 1.0), (-0.2, -0.4, 1.2, 1.0), REST),
    "heart_sign": (REST, (0.5, -0.2, 0.6, 0.8), (0.2, -0.6, 0.5, 0.5), (0.6, -0.8, 0.6, 0.6), (0.9, -0.5, 0.7, 0.7), (0.6, -0.2, 0.6, 0.8), REST),
    "air_kiss": (REST, (0.2, 0.1, 1.4, 1.54), (0.1, 0.1, 1.3, 1.5), (-0.2, -0.6, 0.3, 0.1), (-0.3, -0.8, 0.2, 0.05), REST),
    "caress_face": (REST, (0.0, 0.2, 1.9, 1.4), (-0.1, 0.1, 1.5, 1.5), (0.0, 0.2, 1.9, 1.4), (-0.1, 0.1, 1.5, 1.5), REST),
    "cut_through": (REST, (0.3, 0.3, 1.0, 0.1), (0.3, -0.3, 1.0, 0.1), (0.3, -1.2, 1.0, 0.1), (0.6, -1.2, 1.1, 0.2), REST),
}
BASE_SECONDS = 3.0
DURATION_SPREAD = 0.25
AMPLITUDE_SPREAD = 0.15
OFFSET_STD = 0.03  # rad
WARP_SPREAD = 0.08  # phase shift of the time warp's midpoint
TREMOR_STD = 0.01  # rad


def _smoothstep_path(keyframes: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Pass through the keyframes with zero velocity at each one (cosine easing between them)."""
    position = phase * (len(keyframes) - 1)
    index = np.minimum(position.astype(int), len(keyframes) - 2)
    local = position - index
    ease = (1 - np.cos(np.pi * local)) / 2
    return keyframes[index] * (1 - ease)[:, None] + keyframes[index + 1] * ease[:, None]


def gesture(action: str, rng: np.random.Generator) -> np.ndarray:
    """One demonstration of ``action``: a (T, 4) array of joint angles, T about 110-190."""
    keyframes = np.asarray(KEYFRAMES[action])
    frames = int(round(BASE_SECONDS * RATE_HZ * rng.uniform(1 - DURATION_SPREAD, 1 + DURATION_SPREAD)))
    t = np.linspace(0.0, 1.0, frames)
    warp = rng.uniform(-WARP_SPREAD, WARP_SPREAD)
    phase = np.clip(t + warp * np.sin(np.pi * t), 0.0, 1.0)
    rest = np.asarray(REST)
    amplitude = rng.uniform(1 - AMPLITUDE_SPREAD, 1 + AMPLITUDE_SPREAD)
    path = rest + amplitude * (_smoothstep_path(keyframes, phase) - rest)
    tremor = np.cumsum(rng.normal(0.0, TREMOR_STD, (frames, 4)), axis=0)
    tremor -= np.linspace(0, 1, frames)[:, None] * tremor[-1]  # a bridge: drifts, returns to the path
    return path + rng.normal(0.0, OFFSET_STD, 4) + 0.3 * tremor + rng.normal(0.0, TREMOR_STD, (frames, 4))


def synthetic_dataset(per_action: int = 15, seed: int = 0, table: Lesson | None = None) -> DemoDataset:
    """``per_action`` demonstrations of each action of the table, round-robin like the recorder."""
    table = table or default_lesson()
    unknown = [a for a in table.actions if a not in KEYFRAMES]
    if unknown:
        raise ValueError(f"synthetic gestures exist for {sorted(KEYFRAMES)}, not for {unknown}")
    rng = np.random.default_rng(seed)
    actions = [a for _ in range(per_action) for a in table.actions]
    return DemoDataset.labelled(tuple(gesture(a, rng) for a in actions), tuple(actions), table, RATE_HZ, seed)
