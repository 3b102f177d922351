"""Kinesthetic teaching in simulation: the teacher guides the arm, the robot feels its joints.

A demonstration is recorded as the paper's robot perceived it: the teacher's hand moves along a
gesture path, the compliant arm follows under physics, and the robot samples the *measured*
angles of its four perceived joints at a fixed rate. Playing a joint trajectory back (the robot
moving by itself) goes through the same body, with stiff motors instead.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterator, Mapping

import numpy as np

from cil.behaviours.dataset import DemoDataset
from cil.behaviours.gestures import (VARIATION_RANGES, Gesture, Variation, VariationRanges, draw_variation, hand_path_at,
                                     sample_count)
from cil.behaviours.lesson import Lesson, default_lesson
from cil.sim.nao import REST_POSE, NaoSim, SimConfig
from cil.sim.nao_model import PERCEIVED_JOINTS

DEFAULT_RATE_HZ = 50.0


def steps_per_sample(rate_hz: float, time_step_s: float) -> int:
    """Physics steps between two samples; the sample period must be a whole number of steps."""
    ratio = 1.0 / (rate_hz * time_step_s)
    steps = int(round(ratio))
    if steps < 1 or abs(ratio - steps) > 1e-6:
        raise ValueError(
            f"rate_hz={rate_hz} must divide the physics rate {1.0 / time_step_s:g} Hz into whole steps"
        )
    return steps


def start_posture(variation: Variation) -> dict[str, float]:
    """The arm posture a demonstration starts from: rest, with the teacher's elbow attitude."""
    return {"RElbowYaw": REST_POSE["RElbowYaw"] + variation.elbow_swivel}


def guidance_path(gesture: Gesture, variation: Variation, rate_hz: float, time_step_s: float,
                  ranges: VariationRanges = VARIATION_RANGES) -> np.ndarray:
    """The teacher's hand targets of one demonstration, one per physics step, (N, 3) m.

    N = (T - 1) * steps + 1 for T perceived samples: the path starts at the first sample and
    ends at the last, so the demonstration lasts exactly T samples.
    """
    steps = steps_per_sample(rate_hz, time_step_s)
    samples = sample_count(gesture, variation, rate_hz)
    return hand_path_at(gesture, variation, np.arange((samples - 1) * steps + 1) * time_step_s, ranges)


def resample_path(points: np.ndarray, rate_hz: float, time_step_s: float) -> np.ndarray:
    """Linearly resample rows given at ``rate_hz`` to one per ``time_step_s`` (unchanged if equal)."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or len(points) < 1:
        raise ValueError(f"points must have shape (N>=1, D), got {points.shape}")
    if abs(rate_hz * time_step_s - 1.0) < 1e-9 or len(points) == 1:
        return points
    duration = (len(points) - 1) / rate_hz
    t_new = np.arange(int(np.floor(duration / time_step_s + 1e-9)) + 1) * time_step_s
    t_old = np.arange(len(points)) / rate_hz
    return np.stack([np.interp(t_new, t_old, points[:, d]) for d in range(points.shape[1])], axis=1)


def guided_samples(sim: NaoSim, targets: np.ndarray, posture: Mapping[str, float], steps: int) -> Iterator[np.ndarray]:
    """Kinesthetic teaching, sample by sample: the perceived angles (4,) every ``steps`` steps.

    The arm starts with the hand at ``targets[0]`` in ``posture``; then the hand target moves
    to the next row at every physics step (the teacher's hand moves continuously) and the
    joints are read from the physics state, starting with the start posture itself.
    """
    targets = np.asarray(targets, dtype=float)
    if targets.ndim != 2 or targets.shape[1] != 3 or len(targets) < 1:
        raise ValueError(f"hand targets must have shape (N>=1, 3), got {targets.shape}")
    if not np.isfinite(targets).all():
        raise ValueError("hand targets contain NaN or inf")
    return _guided(sim, targets, posture, steps)  # checked now, not at the first sample


def _guided(sim: NaoSim, targets: np.ndarray, posture: Mapping[str, float], steps: int) -> Iterator[np.ndarray]:
    sim.reset_hand_at(targets[0], posture)
    yield sim.perceived_angles()
    for k in range(1, (len(targets) - 1) // steps + 1):
        for target in targets[(k - 1) * steps + 1 : k * steps + 1]:
            sim.guide_hand(target)
        yield sim.perceived_angles()


def commanded_samples(sim: NaoSim, q_seq: np.ndarray, steps: int) -> Iterator[np.ndarray]:
    """The robot drives its perceived joints along q_seq (T, 4): what they measure, per sample.

    Targets are interpolated linearly between samples so the motors see a smooth reference.
    """
    q_seq = np.asarray(q_seq, dtype=float)
    if q_seq.ndim != 2 or q_seq.shape[1] != len(PERCEIVED_JOINTS) or len(q_seq) < 1:
        raise ValueError(f"q_seq must have shape (T>=1, {len(PERCEIVED_JOINTS)}), got {q_seq.shape}")
    if not np.isfinite(q_seq).all():
        raise ValueError("joint targets contain NaN or inf")
    return _commanded(sim, q_seq, steps)  # checked now, not at the first sample


def _commanded(sim: NaoSim, q_seq: np.ndarray, steps: int) -> Iterator[np.ndarray]:
    sim.reset(dict(zip(PERCEIVED_JOINTS, q_seq[0])))
    yield sim.perceived_angles()
    fractions = np.arange(1, steps + 1) / steps
    for k in range(1, len(q_seq)):
        for f in fractions:
            sim.command_joints(q_seq[k - 1] + f * (q_seq[k] - q_seq[k - 1]))
        yield sim.perceived_angles()


def record_demonstration(sim: NaoSim, gesture: Gesture, variation: Variation, rate_hz: float = DEFAULT_RATE_HZ,
                         ranges: VariationRanges = VARIATION_RANGES) -> np.ndarray:
    """Guide the hand through one demonstration; return the perceived joint angles (T, 4), rad.

    ``ranges`` sets the rhythm jitter and tremor (the rest of the variation is in ``variation``).
    """
    steps = steps_per_sample(rate_hz, sim.config.time_step_s)
    targets = guidance_path(gesture, variation, rate_hz, sim.config.time_step_s, ranges)
    return np.array(list(guided_samples(sim, targets, start_posture(variation), steps)))


def replay_joint_trajectory(sim: NaoSim, q_seq: np.ndarray, rate_hz: float = DEFAULT_RATE_HZ) -> np.ndarray:
    """The robot drives its perceived joints along q_seq (T, 4); return what they measured (T, 4)."""
    steps = steps_per_sample(rate_hz, sim.config.time_step_s)
    return np.array(list(commanded_samples(sim, q_seq, steps)))


def demo_rng(seed: int, action: str, repetition: int) -> np.random.Generator:
    """The generator of one demonstration: independent of table order and of the other demos."""
    return np.random.default_rng([seed, zlib.crc32(action.encode()), repetition])


def record_dataset(
    per_action: int = 15,
    seed: int = 0,
    rate_hz: float = DEFAULT_RATE_HZ,
    lesson: Lesson | None = None,
    progress: Callable[[str], None] | None = None,
    config: SimConfig = SimConfig(),
    variation_scale: float = 1.0,
) -> DemoDataset:
    """Record ``per_action`` demonstrations of every action of the lesson (default: Table I).

    Demonstrations come round-robin (every action once, then again), so any prefix is balanced
    for incremental learning. Labels come from the lesson. Same seed, same dataset, bit for bit.
    ``variation_scale`` widens (or narrows) every range of the lesson's teacher variation
    (``VariationRanges.scaled``); 1 is the teacher of the paper's experiment.
    """
    lesson = lesson or default_lesson()
    ranges = lesson.variation.scaled(variation_scale)
    sequences: list[np.ndarray] = []
    actions: list[str] = []
    total = per_action * len(lesson.actions)
    with NaoSim(config) as sim:
        for repetition in range(per_action):
            for action in lesson.actions:
                gesture = lesson.gesture_of(action)
                variation = draw_variation(gesture, demo_rng(seed, action, repetition), ranges)
                sequences.append(record_demonstration(sim, gesture, variation, rate_hz, ranges))
                actions.append(action)
                if progress is not None:
                    progress(f"{len(sequences)}/{total} {action} ({len(sequences[-1])} frames)")
    return DemoDataset.labelled(tuple(sequences), tuple(actions), lesson, rate_hz, seed, PERCEIVED_JOINTS)
