"""The lesson's gestures as hand paths: plausible durations, seeded variation, today's paths kept."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cil.behaviours.gestures import (
    MAX_REACH,
    MIN_REACH,
    READY_POSITION,
    VARIATION_RANGES,
    draw_variation,
    gesture_duration,
    hand_path,
    nominal_variation,
    sample_count,
)
from cil.behaviours.lesson import default_lesson
from cil.sim.nao_model import RIGHT_SHOULDER
from cil.sim.recording import DEFAULT_RATE_HZ, demo_rng

TABLE_I = default_lesson()
#: The nine gestures' hand paths as `cil record-demos --seed 0` drew them while they were Python
#: (behaviours/gestures.py before issue 21), float32, one per demonstration "<action>/<repetition>".
REFERENCE = Path(__file__).parent / "data" / "hand_paths_seed0.npz"


def test_the_default_lesson_keeps_the_gestures_hand_paths_within_1_mm() -> None:
    reference = np.load(REFERENCE)
    assert len(reference.files) == 15 * len(TABLE_I.actions)
    worst = 0.0
    for key in reference.files:
        action, repetition = key.split("/")
        gesture = TABLE_I.gesture_of(action)
        path = hand_path(gesture, draw_variation(gesture, demo_rng(0, action, int(repetition)), TABLE_I.variation),
                         DEFAULT_RATE_HZ)
        assert path.shape == reference[key].shape, key
        worst = max(worst, float(np.linalg.norm(path - reference[key], axis=1).max()))
    assert worst < 1e-3, f"{1000 * worst:.3f} mm"


@pytest.mark.parametrize("action", TABLE_I.actions)
def test_nominal_gesture_lasts_1_5_to_4_s_and_stays_in_reach(action: str) -> None:
    gesture = TABLE_I.gesture_of(action)
    variation = nominal_variation(gesture)
    assert 1.5 <= gesture_duration(gesture, variation) <= 4.0
    path = hand_path(gesture, variation, 50.0)
    assert path.shape == (sample_count(gesture, variation, 50.0), 3)
    radius = np.linalg.norm(path - np.asarray(RIGHT_SHOULDER), axis=1)
    assert (radius >= MIN_REACH - 1e-9).all() and (radius <= MAX_REACH + 1e-9).all()
    assert np.linalg.norm(path[0] - READY_POSITION) < 0.02


@pytest.mark.parametrize("action", TABLE_I.actions)
def test_variations_are_seeded_bounded_and_visible(action: str) -> None:
    gesture = TABLE_I.gesture_of(action)
    a = draw_variation(gesture, np.random.default_rng(1))
    assert a == draw_variation(gesture, np.random.default_rng(1))
    b = draw_variation(gesture, np.random.default_rng(2))
    assert a != b
    nominal = gesture_duration(gesture, nominal_variation(gesture))
    for v in (a, b):
        assert abs(gesture_duration(gesture, v) / nominal - 1) <= VARIATION_RANGES.duration
        assert abs(v.amplitude - 1) <= VARIATION_RANGES.amplitude
    pa, pb = hand_path(gesture, a, 50.0), hand_path(gesture, b, 50.0)
    n = min(len(pa), len(pb))
    assert np.linalg.norm(pa[:n] - pb[:n], axis=1).max() > 0.01


def test_tremor_is_small_and_only_in_drawn_variations() -> None:
    gesture = TABLE_I.gesture_of("hit_chest")
    nominal = nominal_variation(gesture)
    shaky = type(nominal)(noise_seed=5)
    steady_path, shaky_path = hand_path(gesture, nominal, 50.0), hand_path(gesture, shaky, 50.0)
    assert steady_path.shape == shaky_path.shape
    deviation = np.linalg.norm(shaky_path - steady_path, axis=1)
    assert 0 < np.median(deviation) < 0.02


def test_unknown_action_is_named() -> None:
    with pytest.raises(KeyError, match="unknown action 'wave'"):
        TABLE_I.gesture_of("wave")
