"""The third agent names the teacher's action from the robot's joint states, by itself."""

from __future__ import annotations

import numpy as np
import pytest

from cil.experiment.perception import action_accuracy, held_out_demos, recognition_ms
from cil.sim.action_recognition import DEFAULT_ACTION_PARAMS, ActionRecogniser
from cil.sim.kinematics import hand_positions
from cil.behaviours.lesson import default_lesson
from cil.behaviours.gestures import nominal_variation
from cil.sim.nao import NaoSim
from cil.sim.nao_model import PERCEIVED_JOINTS
from cil.sim.recording import record_demonstration

TABLE_I = default_lesson()
G = TABLE_I.gesture_of  # an action's gesture in Table I

HELD_OUT_SEED = 5
assert HELD_OUT_SEED != DEFAULT_ACTION_PARAMS.seed


@pytest.fixture(scope="module")
def recogniser() -> ActionRecogniser:
    return ActionRecogniser.build(TABLE_I.gestures_by_action)


def test_forward_kinematics_matches_the_simulated_hand() -> None:
    rng = np.random.default_rng(0)
    q = rng.uniform([-2.0, -1.3, -2.0, 0.04], [2.0, 0.3, 2.0, 1.5], size=(8, 4))
    expected = []
    with NaoSim() as sim:
        for row in q:
            sim.reset(dict(zip(PERCEIVED_JOINTS, row)))
            expected.append(sim.hand_position())
    assert np.allclose(hand_positions(q), expected, atol=1e-6)


def test_templates_cover_every_action_from_its_own_seed(recogniser: ActionRecogniser) -> None:
    assert recogniser.actions == TABLE_I.actions
    assert len(recogniser.labels) == len(TABLE_I.actions) * DEFAULT_ACTION_PARAMS.templates_per_action


@pytest.mark.slow
def test_held_out_demonstrations_are_recognised(recogniser: ActionRecogniser) -> None:
    demos = held_out_demos(per_action=5, seed=HELD_OUT_SEED)
    accuracy = action_accuracy(recogniser, demos)
    ms = recognition_ms(recogniser, demos)
    print(f"action accuracy on {len(demos)} held-out demonstrations: {accuracy:.4f}; DTW {ms:.1f} ms/demo")
    assert accuracy >= 0.98
    assert ms < 100.0


def test_a_template_is_recognised_as_its_own_action(recogniser: ActionRecogniser) -> None:
    with NaoSim() as sim:
        seq = record_demonstration(sim, G("cut_through"), nominal_variation(G("cut_through")))
    action, confidence = recogniser.recognise(seq)
    assert action == "cut_through" and confidence == pytest.approx(1.0)
    assert set(recogniser.distances(seq)) == set(TABLE_I.actions)


def test_bad_inputs_are_named() -> None:
    with pytest.raises(ValueError, match=r"shape \(T, 4\)"):
        hand_positions(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="one label per template"):
        ActionRecogniser([np.zeros((3, 4))], [], stride=1)
    with pytest.raises(ValueError, match="at least 2 actions"):
        ActionRecogniser([np.zeros((3, 4))], ["air_kiss"], stride=1)
