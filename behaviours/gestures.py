"""A teacher's gesture as a hand path in the robot's torso frame, and how it varies.

In kinesthetic teaching the teacher holds the robot's right hand and moves it; what the teacher
decides is where the hand goes and when. A gesture is therefore a timed sequence of hand
keyframes (torso frame: x forward, y left, z up, metres), passed through smoothly by a
Catmull-Rom spline. A demonstration is never done twice the same way: ``draw_variation`` draws
its tempo, size, placement, starting posture, rhythm and tremor from a seeded generator.

The gestures themselves are data: a lesson file's ``[gesture.<action>]`` tables
(``behaviours.lesson``; the paper's nine in ``behaviours/table1.toml``). Everything here is
pure numpy, so a lesson can be checked without a simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, model_validator

from cil.sim.nao_model import ARM_REACH, RIGHT_SHOULDER, Vec3

#: Where every demonstration starts: the hand tip of the NAO's arms-down rest posture.
READY_POSITION: Vec3 = (0.118, -0.134, -0.045)
#: The teacher cannot pull the hand further than the arm reaches, nor fold it tighter than the
#: elbow bends: targets are kept in this shell around the shoulder (m).
MIN_REACH = 0.168  # the fully bent elbow (1.54 rad) gives 0.158; stay clear of that limit
MAX_REACH = ARM_REACH - 0.015  # keeps the elbow bent >~40 deg, away from its singular straight pose


class VariationRanges(BaseModel):
    """How much one demonstration may differ from the nominal gesture (uniform draws, half-widths).

    A lesson's ``[variation]`` table overrides any of these for all its gestures."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    duration: float = Field(default=0.25, ge=0, lt=1, description="relative tempo change, +-")
    amplitude: float = Field(default=0.15, ge=0, lt=1, description="relative size of the whole gesture about its centre, +-")
    stretch: float = Field(default=0.05, ge=0, lt=1, description="relative size along each axis, +-, on top of amplitude")
    path_offset_m: float = Field(default=0.02, ge=0, description="shift of the gesture, per axis, +-")
    start_offset_m: float = Field(default=0.02, ge=0, description="shift of the starting hand position, per axis, +-")
    elbow_swivel_rad: float = Field(default=0.15, ge=0, description="how the teacher holds the elbow at the start, +-")
    rhythm: float = Field(default=0.15, ge=0, lt=1, description="relative jitter of each segment's share of the duration, +-")
    tremor_m: float = Field(default=0.0015, ge=0, description="amplitude of the hand's physiological tremor")
    tremor_hz: tuple[PositiveFloat, PositiveFloat] = (5.0, 10.0)

    def scaled(self, factor: float) -> "VariationRanges":
        """Every half-width (not the tremor's frequencies) times ``factor``: a more or less careful teacher."""
        if not factor >= 0:
            raise ValueError(f"variation scale must be >= 0, got {factor}")
        widths = ("duration", "amplitude", "stretch", "path_offset_m", "start_offset_m", "elbow_swivel_rad",
                  "rhythm", "tremor_m")
        return self.model_copy(update={name: getattr(self, name) * factor for name in widths})


VARIATION_RANGES = VariationRanges()
#: Sinusoids per axis that make up the tremor.
TREMOR_COMPONENTS = 3


@dataclass(frozen=True)
class Variation:
    """One demonstration's deviation from the nominal gesture; all of it comes from the seed."""

    duration_scale: float = 1.0
    amplitude: float = 1.0
    stretch: Vec3 = (1.0, 1.0, 1.0)
    path_offset: Vec3 = (0.0, 0.0, 0.0)
    start_offset: Vec3 = (0.0, 0.0, 0.0)
    elbow_swivel: float = 0.0  # rad added to RElbowYaw of the rest pose the arm starts from
    noise_seed: int | None = None  # rhythm and tremor; None: metronomic and steady


class Gesture(BaseModel):
    """A nominal gesture: keyframes around a centre, and the time to reach each from the last.

    The hand starts at READY_POSITION, reaches ``centre + points[0]`` after ``times[0]`` s, and so
    on. A repeated point is a pause; a reversal is a stop.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    centre: Vec3 = Field(description="torso frame, m: x forward, y left, z up")
    points: tuple[Vec3, ...] = Field(min_length=1, description="keyframes relative to the centre, m")
    times: tuple[PositiveFloat, ...] = Field(min_length=1, description="s from the previous keyframe to each")
    elbow_swivel: float = Field(
        default=0.0, description="how the teacher sets the elbow before starting (rad added to RElbowYaw of the "
        "rest pose): the same hand path with the elbow out or tucked in is a different posture")

    @model_validator(mode="after")
    def _a_time_per_point(self) -> "Gesture":
        if len(self.times) != len(self.points):
            raise ValueError(f"times has {len(self.times)} entries and points {len(self.points)}: give the time "
                             "to reach each point from the one before")
        return self

    @property
    def duration(self) -> float:
        return float(sum(self.times))


def _uniform(rng: np.random.Generator, half_width: float) -> float:
    return float(rng.uniform(-half_width, half_width))


def _uniform3(rng: np.random.Generator, half_width: float) -> Vec3:
    x, y, z = (float(v) for v in rng.uniform(-half_width, half_width, 3))
    return (x, y, z)


def draw_variation(gesture: Gesture, rng: np.random.Generator, ranges: VariationRanges = VARIATION_RANGES) -> Variation:
    """A random demonstration of ``gesture``: every field drawn uniformly within ``ranges``."""
    sx, sy, sz = _uniform3(rng, ranges.stretch)
    return Variation(
        duration_scale=1.0 + _uniform(rng, ranges.duration),
        amplitude=1.0 + _uniform(rng, ranges.amplitude),
        stretch=(1.0 + sx, 1.0 + sy, 1.0 + sz),
        path_offset=_uniform3(rng, ranges.path_offset_m),
        start_offset=_uniform3(rng, ranges.start_offset_m),
        elbow_swivel=gesture.elbow_swivel + _uniform(rng, ranges.elbow_swivel_rad),
        noise_seed=int(rng.integers(2**31)),
    )


def nominal_variation(gesture: Gesture) -> Variation:
    """The gesture as designed: nominal tempo, size and place, no rhythm jitter, no tremor."""
    return Variation(elbow_swivel=gesture.elbow_swivel)


def gesture_duration(gesture: Gesture, variation: Variation) -> float:
    """Length of the demonstration in seconds."""
    return gesture.duration * variation.duration_scale


def sample_count(gesture: Gesture, variation: Variation, rate_hz: float) -> int:
    """Samples of a demonstration at rate_hz, both ends included."""
    return int(round(gesture_duration(gesture, variation) * rate_hz)) + 1


def keyframes(gesture: Gesture, variation: Variation, ranges: VariationRanges = VARIATION_RANGES) -> tuple[
    np.ndarray, np.ndarray
]:
    """Keyframe times (K,) from 0 s and hand positions (K, 3) of one demonstration."""
    shape = np.asarray(gesture.points) * variation.amplitude * np.asarray(variation.stretch)
    points = np.asarray(gesture.centre) + np.asarray(variation.path_offset) + shape
    start = np.asarray(READY_POSITION) + np.asarray(variation.start_offset)
    points = np.vstack([start, points])
    shares = np.asarray(gesture.times)
    if variation.noise_seed is not None:
        rng = np.random.default_rng(variation.noise_seed)
        shares = shares * (1.0 + rng.uniform(-ranges.rhythm, ranges.rhythm, len(shares)))
    times = np.concatenate([[0.0], np.cumsum(shares)])
    return times * gesture_duration(gesture, variation) / times[-1], points


def _within_reach(points: np.ndarray) -> np.ndarray:
    """Pull each point radially into the arm's reachable shell around the shoulder.

    Applied to the path, not the keyframes: a straight sweep from the rest position to above
    the head would otherwise cut through the shoulder, where the hand cannot go.
    """
    rel = points - np.asarray(RIGHT_SHOULDER)
    r = np.linalg.norm(rel, axis=1, keepdims=True)
    return np.asarray(RIGHT_SHOULDER) + rel * np.clip(r, MIN_REACH, MAX_REACH) / r


def _catmull_rom(times: np.ndarray, points: np.ndarray, t: np.ndarray) -> np.ndarray:
    """C1 cubic through the keyframes: Catmull-Rom tangents, at rest at both ends."""
    tangents = np.zeros_like(points)
    tangents[1:-1] = (points[2:] - points[:-2]) / (times[2:] - times[:-2])[:, None]
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    h = (times[seg + 1] - times[seg])[:, None]
    s = np.clip((t - times[seg])[:, None] / h, 0.0, 1.0)
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * points[seg] + h10 * h * tangents[seg] + h01 * points[seg + 1] + h11 * h * tangents[seg + 1]


def _tremor(t: np.ndarray, seed: int, ranges: VariationRanges) -> np.ndarray:
    """Physiological tremor: a few sinusoids per axis at random frequencies and phases."""
    rng = np.random.default_rng([seed, 1])
    freq = rng.uniform(*ranges.tremor_hz, (TREMOR_COMPONENTS, 3))
    phase = rng.uniform(0, 2 * math.pi, (TREMOR_COMPONENTS, 3))
    waves = np.sin(2 * math.pi * freq[None] * t[:, None, None] + phase[None])
    return ranges.tremor_m / math.sqrt(TREMOR_COMPONENTS) * waves.sum(axis=1)


def hand_path_at(gesture: Gesture, variation: Variation, times_s: np.ndarray,
                 ranges: VariationRanges = VARIATION_RANGES) -> np.ndarray:
    """Hand positions (N, 3) at the given times (s from the start; clamped to the duration)."""
    key_t, key_p = keyframes(gesture, variation, ranges)
    t = np.clip(np.asarray(times_s, dtype=float), 0.0, key_t[-1])
    path = _catmull_rom(key_t, key_p, t)
    if variation.noise_seed is not None:
        path = path + _tremor(t, variation.noise_seed, ranges)
    return _within_reach(path)


def hand_path(gesture: Gesture, variation: Variation, rate_hz: float) -> np.ndarray:
    """Hand positions (N, 3) sampled at rate_hz over the whole demonstration, both ends included."""
    n = sample_count(gesture, variation, rate_hz)
    return hand_path_at(gesture, variation, np.arange(n) / rate_hz)
