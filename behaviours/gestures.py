"""The teacher's nine gestures (Table I) as hand paths in the robot's torso frame.

In kinesthetic teaching the teacher holds the robot's right hand and moves it; what the teacher
decides is where the hand goes and when. Each action is therefore a timed sequence of hand
keyframes (torso frame: x forward, y left, z up, metres), passed through smoothly by a
Catmull-Rom spline. A demonstration is never done twice the same way: ``draw_variation`` draws
its tempo, size, placement, starting posture, rhythm and tremor from a seeded generator.

The keyframes were placed inside the NAO right arm's workspace (a thick shell 0.15-0.22 m around
the shoulder, see ``sim.nao_model``) and chosen so that the actions differ in joint space:
where the hand works (above the head, at the chest, at the mouth, far in front), which way it
swings, and how often it repeats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from cil.sim.nao_model import ARM_REACH, RIGHT_SHOULDER, Vec3

#: Action ids, in the order of the concept table (behaviours/concepts.toml).
ACTIONS: tuple[str, ...] = (
    "strike_right",
    "strike_left",
    "hit_head",
    "hit_chest",
    "fist_up_down",
    "heart_sign",
    "air_kiss",
    "caress_face",
    "cut_through",
)

#: Where every demonstration starts: the hand tip of the NAO's arms-down rest posture.
READY_POSITION: Vec3 = (0.118, -0.134, -0.045)
#: The teacher cannot pull the hand further than the arm reaches, nor fold it tighter than the
#: elbow bends: targets are kept in this shell around the shoulder (m).
MIN_REACH = 0.168  # the fully bent elbow (1.54 rad) gives 0.158; stay clear of that limit
MAX_REACH = ARM_REACH - 0.015  # keeps the elbow bent >~40 deg, away from its singular straight pose


@dataclass(frozen=True)
class VariationRanges:
    """How much one demonstration may differ from the nominal gesture (uniform draws)."""

    duration: float = 0.25  # relative, +-
    amplitude: float = 0.15  # relative size of the whole gesture about its centre, +-
    stretch: float = 0.05  # relative size along each axis, +-, on top of amplitude
    path_offset_m: float = 0.02  # shift of the gesture, per axis, +-
    start_offset_m: float = 0.02  # shift of the starting hand position, per axis, +-
    elbow_swivel_rad: float = 0.15  # how the teacher holds the elbow at the start, +-
    rhythm: float = 0.15  # relative jitter of each segment's share of the duration, +-
    tremor_m: float = 0.0015  # amplitude of the hand's physiological tremor
    tremor_hz: tuple[float, float] = (5.0, 10.0)

    def scaled(self, factor: float) -> "VariationRanges":
        """Every half-width (not the tremor's frequencies) times ``factor``: a more or less careful teacher."""
        if not factor >= 0:
            raise ValueError(f"variation scale must be >= 0, got {factor}")
        widths = ("duration", "amplitude", "stretch", "path_offset_m", "start_offset_m", "elbow_swivel_rad",
                  "rhythm", "tremor_m")
        return replace(self, **{name: getattr(self, name) * factor for name in widths})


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


@dataclass(frozen=True)
class Gesture:
    """A nominal gesture: keyframes around a centre, and the time to reach each from the last.

    The hand starts at READY_POSITION, reaches ``centre + points[0]`` after ``times[0]`` s, and so
    on. A repeated point is a pause; a reversal is a stop.
    """

    centre: Vec3
    points: tuple[Vec3, ...]
    times: tuple[float, ...]
    #: How the teacher sets the elbow before starting (rad added to RElbowYaw of the rest pose):
    #: the same hand path with the elbow out or tucked in is a different posture.
    elbow_swivel: float = 0.0

    @property
    def duration(self) -> float:
        return float(sum(self.times))


def _heart(width: float, height: float, n: int) -> tuple[Vec3, ...]:
    """n+1 points around the classic heart curve in the frontal (y, z) plane, top cusp first."""
    t = np.linspace(0.0, 2 * math.pi, n + 1)
    y = 16 * np.sin(t) ** 3
    z = 13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t)
    y, z = y * width / 32, (z - 5) * height / 29  # cusp at the origin, tip at -height
    return tuple((0.0, float(a), float(b)) for a, b in zip(-y, z))


def _taps(approach: Vec3, up: Vec3, down: Vec3, taps: int, times: tuple[float, float, float]) -> tuple[
    tuple[Vec3, ...], tuple[float, ...]
]:
    """Keyframes of a repeated hit: approach, then (up, down) x taps, back up."""
    t_approach, t_down, t_up = times
    points = [approach, up] + [down, up] * taps
    durations = [t_approach, t_up] + [t_down, t_up] * taps
    return tuple(points), tuple(durations)


_HIT_HEAD = _taps((0.04, -0.05, -0.06), (0.0, 0.0, 0.0), (0.0, 0.01, -0.05), 3, (0.6, 0.14, 0.26))
_HIT_CHEST = _taps((0.0, -0.03, -0.02), (0.0, 0.0, 0.0), (-0.08, 0.035, -0.03), 3, (0.6, 0.14, 0.28))
_HEART = _heart(width=0.12, height=0.11, n=12)

#: The nine nominal gestures. Centres are in the torso frame; points are relative to the centre.
GESTURES: dict[str, Gesture] = {
    # Forehand swing at the third agent: raise the hand, wind up out to the right, strike across
    # to the front-left.
    "strike_right": Gesture(
        centre=(0.13, -0.13, 0.13),
        points=(
            (0.03, 0.0, -0.02), (-0.03, -0.10, 0.04), (-0.04, -0.11, 0.05), (0.05, 0.06, 0.0), (0.01, 0.13, -0.05),
            (0.01, 0.07, -0.11),
        ),
        times=(0.5, 0.45, 0.3, 0.2, 0.2, 0.7),
    ),
    # Backhand swing: wind up high at the left, strike down and out to the right.
    "strike_left": Gesture(
        centre=(0.13, -0.11, 0.11),
        points=((0.0, 0.10, 0.09), (-0.01, 0.11, 0.10), (0.03, -0.05, -0.06), (-0.01, -0.14, -0.11), (0.0, -0.07, -0.13)),
        times=(0.85, 0.35, 0.2, 0.2, 0.7),
    ),
    # Raise the hand over the head and hit its crown three times.
    "hit_head": Gesture(centre=(0.02, -0.05, 0.295), points=_HIT_HEAD[0], times=_HIT_HEAD[1]),
    # Hit the chest three times, the forearm swinging in and out.
    "hit_chest": Gesture(centre=(0.15, -0.05, 0.01), points=_HIT_CHEST[0], times=_HIT_CHEST[1]),
    # Pump the fist up and down beside the body, two and a half times.
    "fist_up_down": Gesture(
        centre=(0.14, -0.16, 0.12),
        points=((-0.01, 0.01, 0.11), (0.01, 0.0, -0.10), (-0.01, 0.01, 0.11), (0.01, 0.0, -0.10), (-0.01, 0.01, 0.11)),
        times=(0.7, 0.42, 0.42, 0.42, 0.42),
    ),
    # Draw a heart in the air in front of the chest, cusp first, right lobe first.
    "heart_sign": Gesture(
        centre=(0.16, -0.10, 0.15),
        points=_HEART + ((0.01, 0.0, 0.0),),
        times=(0.7,) + (0.22,) * (len(_HEART) - 1) + (0.4,),
    ),
    # Bring the hand to the mouth, hold the kiss, throw it forward and out; elbow tucked in.
    "air_kiss": Gesture(
        centre=(0.10, -0.02, 0.19),
        points=((0.01, -0.01, -0.01), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.08, -0.11, 0.02), (0.07, -0.13, 0.0)),
        times=(0.8, 0.3, 0.5, 0.35, 0.6),
        elbow_swivel=0.45,
    ),
    # Stroke the third agent's cheek slowly, side to side at face height, two and a half times,
    # the elbow raised so the palm faces the cheek.
    "caress_face": Gesture(
        centre=(0.13, -0.06, 0.215),
        points=((0.0, 0.045, 0.0), (0.01, -0.045, -0.02), (0.0, 0.045, 0.0), (0.01, -0.045, -0.02), (0.0, 0.045, 0.0)),
        times=(0.9, 0.6, 0.6, 0.6, 0.6),
        elbow_swivel=-0.8,
    ),
    # Raise the flat hand high, chop down through the air in one stroke, hold, draw back.
    "cut_through": Gesture(
        centre=(0.14, -0.12, 0.14),
        points=(
            (-0.04, 0.02, 0.14), (-0.04, 0.02, 0.145), (0.05, 0.03, 0.02), (0.04, 0.03, -0.11), (0.03, 0.03, -0.12),
            (0.01, 0.0, -0.07),
        ),
        times=(0.8, 0.3, 0.13, 0.13, 0.3, 0.6),
    ),
}


def _check_action(action: str) -> Gesture:
    try:
        return GESTURES[action]
    except KeyError:
        raise KeyError(f"unknown action {action!r}; known: {list(ACTIONS)}") from None


def _uniform(rng: np.random.Generator, half_width: float) -> float:
    return float(rng.uniform(-half_width, half_width))


def _uniform3(rng: np.random.Generator, half_width: float) -> Vec3:
    x, y, z = (float(v) for v in rng.uniform(-half_width, half_width, 3))
    return (x, y, z)


def draw_variation(action: str, rng: np.random.Generator, ranges: VariationRanges = VARIATION_RANGES) -> Variation:
    """A random demonstration of ``action``: every field drawn uniformly within ``ranges``."""
    gesture = _check_action(action)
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


def nominal_variation(action: str) -> Variation:
    """The gesture as designed: nominal tempo, size and place, no rhythm jitter, no tremor."""
    return Variation(elbow_swivel=_check_action(action).elbow_swivel)


def gesture_duration(action: str, variation: Variation) -> float:
    """Length of the demonstration in seconds."""
    return _check_action(action).duration * variation.duration_scale


def sample_count(action: str, variation: Variation, rate_hz: float) -> int:
    """Samples of a demonstration at rate_hz, both ends included."""
    return int(round(gesture_duration(action, variation) * rate_hz)) + 1


def keyframes(action: str, variation: Variation, ranges: VariationRanges = VARIATION_RANGES) -> tuple[
    np.ndarray, np.ndarray
]:
    """Keyframe times (K,) from 0 s and hand positions (K, 3) of one demonstration."""
    gesture = _check_action(action)
    shape = np.asarray(gesture.points) * variation.amplitude * np.asarray(variation.stretch)
    points = np.asarray(gesture.centre) + np.asarray(variation.path_offset) + shape
    start = np.asarray(READY_POSITION) + np.asarray(variation.start_offset)
    points = np.vstack([start, points])
    shares = np.asarray(gesture.times)
    if variation.noise_seed is not None:
        rng = np.random.default_rng(variation.noise_seed)
        shares = shares * (1.0 + rng.uniform(-ranges.rhythm, ranges.rhythm, len(shares)))
    times = np.concatenate([[0.0], np.cumsum(shares)])
    return times * gesture_duration(action, variation) / times[-1], points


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


def hand_path_at(action: str, variation: Variation, times_s: np.ndarray, ranges: VariationRanges = VARIATION_RANGES) -> np.ndarray:
    """Hand positions (N, 3) at the given times (s from the start; clamped to the duration)."""
    key_t, key_p = keyframes(action, variation, ranges)
    t = np.clip(np.asarray(times_s, dtype=float), 0.0, key_t[-1])
    path = _catmull_rom(key_t, key_p, t)
    if variation.noise_seed is not None:
        path = path + _tremor(t, variation.noise_seed, ranges)
    return _within_reach(path)


def hand_path(action: str, variation: Variation, rate_hz: float) -> np.ndarray:
    """Hand positions (N, 3) sampled at rate_hz over the whole demonstration, both ends included."""
    n = sample_count(action, variation, rate_hz)
    return hand_path_at(action, variation, np.arange(n) / rate_hz)
