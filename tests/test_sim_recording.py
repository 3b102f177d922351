"""Kinesthetic recording: measured joints, within limits, deterministic per seed, replayable."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from cil.behaviours.lesson import default_lesson
from cil.behaviours.gestures import draw_variation, nominal_variation, sample_count
from cil.sim.nao import NaoSim
from cil.sim.nao_model import PERCEIVED_JOINTS
from cil.sim.recording import (
    demo_rng,
    guidance_path,
    record_dataset,
    record_demonstration,
    replay_joint_trajectory,
    start_posture,
    steps_per_sample,
)

TABLE_I = default_lesson()
G = TABLE_I.gesture_of  # an action's gesture in Table I

RATE_HZ = 50.0


@pytest.fixture(scope="module")
def sim() -> NaoSim:
    with NaoSim() as s:
        yield s


@pytest.mark.parametrize("action", TABLE_I.actions)
def test_joints_stay_within_their_limits(sim: NaoSim, action: str) -> None:
    index = [sim.movable_joints.index(n) for n in PERCEIVED_JOINTS]
    lower, upper = sim.lower[index], sim.upper[index]
    for variation in (nominal_variation(G(action)), draw_variation(G(action), demo_rng(7, action, 0))):
        q = record_demonstration(sim, G(action), variation, RATE_HZ)
        assert q.shape == (sample_count(G(action), variation, RATE_HZ), 4)
        assert (q > lower).all() and (q < upper).all(), (q.min(0) - lower, upper - q.max(0))


def test_recorded_angles_are_the_measured_joint_states_not_the_commands(sim: NaoSim) -> None:
    action = "strike_right"
    variation = draw_variation(G(action), demo_rng(0, action, 0))
    recorded = record_demonstration(sim, G(action), variation, RATE_HZ)
    steps = steps_per_sample(RATE_HZ, sim.config.time_step_s)
    targets = guidance_path(G(action), variation, RATE_HZ, sim.config.time_step_s)
    joints = [sim._joint[n] for n in PERCEIVED_JOINTS]
    measured, commanded = [], []
    sim.reset_hand_at(targets[0], start_posture(variation))
    for i, target in enumerate(targets[1:], start=1):
        command = sim.guide_hand(target)
        if i % steps == 0:
            states = p.getJointStates(sim._robot, joints, physicsClientId=sim._client)
            measured.append([s[0] for s in states])
            commanded.append(command)
    np.testing.assert_array_equal(recorded[1:], np.array(measured))
    lag = np.abs(recorded[1:] - np.array(commanded))
    assert lag.max() > 0.02 and lag.mean() > 1e-3


def test_same_seed_same_dataset_other_seed_other_dataset() -> None:
    first, again, other = (record_dataset(per_action=1, seed=s) for s in (3, 3, 4))
    assert first.action == again.action == other.action
    for a, b in zip(first.sequences, again.sequences):
        np.testing.assert_array_equal(a, b)
    assert all(a.shape != b.shape or not np.array_equal(a, b) for a, b in zip(first.sequences, other.sequences))


def test_dataset_labels_follow_the_concept_table() -> None:
    table = default_lesson()
    messages: list[str] = []
    dataset = record_dataset(per_action=1, seed=0, progress=messages.append)
    assert dataset.action == table.actions
    assert dataset.concept == tuple(table.concept_of(a) for a in table.actions)
    assert dataset.effect == tuple(table.effect_of(a) for a in table.actions)
    assert dataset.joints == PERCEIVED_JOINTS and dataset.rate_hz == RATE_HZ
    assert len(messages) == len(table.actions) and messages[-1].startswith("9/9")


def test_replay_follows_a_recorded_demonstration(sim: NaoSim) -> None:
    action = "heart_sign"
    recorded = record_demonstration(sim, G(action), draw_variation(G(action), demo_rng(0, action, 0)), RATE_HZ)
    replayed = replay_joint_trajectory(sim, recorded, RATE_HZ)
    assert replayed.shape == recorded.shape
    assert np.abs(replayed - recorded).mean() < 0.03


def test_rate_must_divide_the_physics_rate() -> None:
    with pytest.raises(ValueError, match="whole steps"):
        steps_per_sample(30.0, 1.0 / 100.0)
