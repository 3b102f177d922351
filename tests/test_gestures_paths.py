"""The nine gestures as hand paths: the table's actions, plausible durations, seeded variation."""

from __future__ import annotations

import numpy as np
import pytest

from cil.behaviours.concepts import default_concept_table
from cil.behaviours.gestures import (
    ACTIONS,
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
from cil.sim.nao_model import RIGHT_SHOULDER


def test_actions_are_the_concept_tables() -> None:
    assert ACTIONS == default_concept_table().actions


@pytest.mark.parametrize("action", ACTIONS)
def test_nominal_gesture_lasts_1_5_to_4_s_and_stays_in_reach(action: str) -> None:
    variation = nominal_variation(action)
    assert 1.5 <= gesture_duration(action, variation) <= 4.0
    path = hand_path(action, variation, 50.0)
    assert path.shape == (sample_count(action, variation, 50.0), 3)
    radius = np.linalg.norm(path - np.asarray(RIGHT_SHOULDER), axis=1)
    assert (radius >= MIN_REACH - 1e-9).all() and (radius <= MAX_REACH + 1e-9).all()
    assert np.linalg.norm(path[0] - READY_POSITION) < 0.02


@pytest.mark.parametrize("action", ACTIONS)
def test_variations_are_seeded_bounded_and_visible(action: str) -> None:
    a = draw_variation(action, np.random.default_rng(1))
    assert a == draw_variation(action, np.random.default_rng(1))
    b = draw_variation(action, np.random.default_rng(2))
    assert a != b
    nominal = gesture_duration(action, nominal_variation(action))
    for v in (a, b):
        assert abs(gesture_duration(action, v) / nominal - 1) <= VARIATION_RANGES.duration
        assert abs(v.amplitude - 1) <= VARIATION_RANGES.amplitude
    pa, pb = hand_path(action, a, 50.0), hand_path(action, b, 50.0)
    n = min(len(pa), len(pb))
    assert np.linalg.norm(pa[:n] - pb[:n], axis=1).max() > 0.01


def test_tremor_is_small_and_only_in_drawn_variations() -> None:
    action = "hit_chest"
    nominal = nominal_variation(action)
    shaky = type(nominal)(noise_seed=5)
    steady_path, shaky_path = hand_path(action, nominal, 50.0), hand_path(action, shaky, 50.0)
    assert steady_path.shape == shaky_path.shape
    deviation = np.linalg.norm(shaky_path - steady_path, axis=1)
    assert 0 < np.median(deviation) < 0.02


def test_unknown_action_is_named() -> None:
    with pytest.raises(KeyError, match="unknown action 'wave'"):
        nominal_variation("wave")
