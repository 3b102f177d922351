"""The NAO URDF: generated from sim/nao_model.py, valid for any URDF reader, loads in pybullet."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pybullet as p
import pytest

from cil.sim.nao import NaoSim
from cil.sim.nao_model import HEAD_JOINTS, LEFT_ARM_JOINTS, RIGHT_ARM_JOINTS
from cil.sim.urdf import URDF_PATH, build_urdf

#: Limits of the right arm from the NAO documentation (team notes), rad.
DOCUMENTED_LIMITS = {
    "RShoulderPitch": (-2.08567, 2.08567),
    "RShoulderRoll": (-1.32645, 0.314159),
    "RElbowYaw": (-2.08567, 2.08567),
    "RElbowRoll": (0.0349066, 1.54462),
    "RWristYaw": (-1.82387, 1.82387),
}
RIGHT_CHAIN = ("torso", "RShoulder", "RBicep", "RElbow", "RForeArm", "r_wrist", "r_gripper")


@pytest.fixture(scope="module")
def robot() -> ET.Element:
    return ET.parse(URDF_PATH).getroot()


def test_committed_urdf_is_what_the_writer_produces() -> None:
    assert URDF_PATH.read_text(encoding="utf-8") == build_urdf(), "regenerate with `python -m sim.urdf`"


def test_every_link_has_a_positive_mass_and_inertia(robot: ET.Element) -> None:
    for link in robot.iter("link"):
        inertial = link.find("inertial")
        assert inertial is not None, link.get("name")
        assert float(inertial.find("mass").get("value")) > 0
        inertia = inertial.find("inertia")
        assert all(float(inertia.get(k)) > 0 for k in ("ixx", "iyy", "izz")), link.get("name")


def test_revolute_joints_have_limits_effort_and_velocity(robot: ET.Element) -> None:
    revolute = {j.get("name"): j for j in robot.iter("joint") if j.get("type") == "revolute"}
    assert set(revolute) == set(RIGHT_ARM_JOINTS + LEFT_ARM_JOINTS + HEAD_JOINTS)
    for name, joint in revolute.items():
        limit = joint.find("limit")
        assert float(limit.get("lower")) < float(limit.get("upper")), name
        assert float(limit.get("effort")) > 0 and float(limit.get("velocity")) > 0, name
    for name, (lower, upper) in DOCUMENTED_LIMITS.items():
        limit = revolute[name].find("limit")
        assert (float(limit.get("lower")), float(limit.get("upper"))) == pytest.approx((lower, upper), abs=1e-5)


def test_right_arm_chain_runs_from_torso_to_hand(robot: ET.Element) -> None:
    parent_of = {j.find("child").get("link"): j.find("parent").get("link") for j in robot.iter("joint")}
    chain = ["r_gripper"]
    while chain[-1] in parent_of:
        chain.append(parent_of[chain[-1]])
    assert tuple(reversed(chain)) == RIGHT_CHAIN
    joints = {j.get("name"): j for j in robot.iter("joint")}
    assert joints["RShoulderPitch"].find("origin").get("xyz") == "0 -0.098 0.1"
    assert joints["RElbowYaw"].find("origin").get("xyz") == "0.105 -0.015 0"


def test_urdf_loads_in_pybullet_with_nao_mass() -> None:
    with NaoSim() as sim:
        cid, body = sim._client, sim._robot
        mass = sum(p.getDynamicsInfo(body, i, physicsClientId=cid)[0] for i in range(p.getNumJoints(body, physicsClientId=cid)))
        mass += 1.05  # the fixed base reports mass 0 in pybullet; the torso's mass is in the URDF
        assert set(sim.movable_joints) == set(RIGHT_ARM_JOINTS + LEFT_ARM_JOINTS + HEAD_JOINTS)
        assert mass == pytest.approx(5.3, abs=0.1)
