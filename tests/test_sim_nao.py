"""NaoSim: one DIRECT client, guided and commanded motion, proprioception, camera, touch."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from cil.sim.nao import NaoSim
from cil.sim.nao_model import PERCEIVED_JOINTS


@pytest.fixture
def sim() -> NaoSim:
    with NaoSim() as s:
        yield s


def test_close_disconnects_the_client() -> None:
    sim = NaoSim()
    client = sim._client
    sim.close()
    sim.close()
    assert not p.getConnectionInfo(client)["isConnected"]


def test_guided_hand_reaches_a_held_target(sim: NaoSim) -> None:
    target = np.array([0.16, -0.10, 0.14])
    for _ in range(150):
        command = sim.guide_hand(target)
    assert np.linalg.norm(sim.hand_position() - target) < 0.005
    assert command.shape == (len(PERCEIVED_JOINTS),)
    assert sim.time_s == pytest.approx(150 * sim.config.time_step_s)


def test_commanded_joints_are_tracked(sim: NaoSim) -> None:
    target = np.array([0.3, -0.4, 1.0, 0.8])
    for _ in range(100):
        sim.command_joints(target)
    assert np.abs(sim.perceived_angles() - target).max() < 0.02


def test_reset_at_hand_starts_there_at_rest(sim: NaoSim) -> None:
    error = sim.reset_hand_at([0.17, -0.15, 0.10])
    assert error < 0.002
    assert sim.time_s == 0.0


def test_camera_sees_the_hand_raised_in_front(sim: NaoSim) -> None:
    rest = sim.camera_image()
    assert rest.shape == (120, 160, 3) and rest.dtype == np.uint8
    sim.reset_hand_at([0.17, -0.04, 0.20])
    raised = sim.camera_image()
    assert np.abs(raised.astype(int) - rest).mean() > 1.0


def test_caress_presses_the_tactile_sensor_for_its_strokes(sim: NaoSim) -> None:
    assert not sim.tactile_pressed
    sim.touch_head(strokes=1)
    pressed = []
    for _ in range(round(1.2 * sim.config.caress_stroke_s / sim.config.time_step_s)):
        pressed.append(sim.tactile_pressed)
        sim.step()
    assert pressed[0] and np.mean(pressed) > 0.5
    assert not sim.tactile_pressed


def test_reset_rejects_unknown_joints(sim: NaoSim) -> None:
    with pytest.raises(KeyError, match="unknown joints"):
        sim.reset({"RKnee": 0.0})
