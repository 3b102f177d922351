"""The NAO's published dimensions, joint limits and masses, in one place.

Everything else reads its numbers from here: the URDF writer (``sim.urdf``), the simulator
(``sim.nao``) and the teacher's gestures (``behaviours.gestures``, which needs to know where the
shoulder is and how far the arm reaches). Pure data, no pybullet import.

Sources: Aldebaran's documentation for the NAO H25 V3.3 (links and joints pages; V4/V5 share
the arm kinematics) and the public ``nao_description`` URDF, as summarised in the team notes.
Metres, radians, kilograms; frame x forward, y left, z up, from the torso. Motor efforts and
velocities are rounded figures of the NAO's arm motors; the masses are rounded from the
documented link masses and sum to about the robot's 5.3 kg.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Vec3 = tuple[float, float, float]
JointType = Literal["revolute", "fixed"]
Shape = Literal["box", "cylinder_x", "cylinder_z", "sphere"]

# Lengths from the documentation.
SHOULDER_OFFSET_Y = 0.098
SHOULDER_OFFSET_Z = 0.100
UPPER_ARM_LENGTH = 0.105
ELBOW_OFFSET_Y = 0.015
LOWER_ARM_LENGTH = 0.05595
HAND_OFFSET_X = 0.05775
HAND_OFFSET_Z = 0.01231
NECK_OFFSET_Z = 0.1265
CAMERA_TOP_OFFSET: Vec3 = (0.0539, 0.0, 0.0679)  # in the head frame
CAMERA_HFOV_DEG = 47.8
CAMERA_VFOV_DEG = 36.8

#: Where the right shoulder joints sit in the torso frame.
RIGHT_SHOULDER: Vec3 = (0.0, -SHOULDER_OFFSET_Y, SHOULDER_OFFSET_Z)
#: Shoulder-to-hand-tip distance of the straight arm (~0.219 m).
ARM_REACH = (
    (UPPER_ARM_LENGTH + LOWER_ARM_LENGTH + HAND_OFFSET_X) ** 2 + ELBOW_OFFSET_Y**2 + HAND_OFFSET_Z**2
) ** 0.5

#: Head sphere (centre above the neck joint, radius) and the tactile pad on its crown.
HEAD_CENTRE_Z = 0.055
HEAD_RADIUS = 0.06
TACTILE_PAD_Z = HEAD_CENTRE_Z + HEAD_RADIUS - 0.002
TACTILE_PAD_RADIUS = 0.032
TACTILE_PAD_THICKNESS = 0.006

#: The 4-D perception of the paper, in column order.
PERCEIVED_JOINTS: tuple[str, ...] = ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll")
RIGHT_ARM_JOINTS: tuple[str, ...] = PERCEIVED_JOINTS + ("RWristYaw",)
LEFT_ARM_JOINTS: tuple[str, ...] = ("LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll", "LWristYaw")
HEAD_JOINTS: tuple[str, ...] = ("HeadYaw", "HeadPitch")

#: Link names the simulator looks up.
TORSO_LINK = "torso"
HAND_TIP_LINK = "r_gripper"
CAMERA_LINK = "CameraTop_frame"
TACTILE_LINK = "HeadTouch"


@dataclass(frozen=True)
class Limit:
    lower: float
    upper: float
    effort: float  # N m
    velocity: float  # rad/s


@dataclass(frozen=True)
class Body:
    """A link's single piece of geometry; its inertia follows from shape and mass."""

    shape: Shape
    size: Vec3  # box: full extents; cylinder: (radius, length, 0); sphere: (radius, 0, 0)
    centre: Vec3  # in the link frame
    mass: float
    colour: str  # material name, see MATERIALS


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str
    child: str
    kind: JointType
    origin: Vec3
    axis: Vec3 = (0.0, 0.0, 0.0)
    limit: Limit | None = None


@dataclass(frozen=True)
class Link:
    name: str
    body: Body | None  # None: a frame only (camera, hand tip), given a token mass


MATERIALS: dict[str, tuple[float, float, float, float]] = {
    "white": (0.92, 0.92, 0.90, 1.0),
    "grey": (0.45, 0.45, 0.48, 1.0),
    "orange": (0.95, 0.55, 0.15, 1.0),
    "dark": (0.15, 0.15, 0.18, 1.0),
}

#: Mass and inertia given to frame-only links; every URDF link needs an <inertial>.
FRAME_MASS = 1e-3

_PITCH_LIMIT = Limit(-2.08567, 2.08567, effort=1.33, velocity=8.27)
_ELBOW_YAW_LIMIT = Limit(-2.08567, 2.08567, effort=1.55, velocity=8.27)
_WRIST_LIMIT = Limit(-1.82387, 1.82387, effort=0.41, velocity=24.6)

#: Joint limits of the right arm (documentation); the left arm mirrors the roll joints.
RIGHT_ARM_LIMITS: dict[str, Limit] = {
    "RShoulderPitch": _PITCH_LIMIT,
    "RShoulderRoll": Limit(-1.32645, 0.314159, effort=1.78, velocity=7.19),
    "RElbowYaw": _ELBOW_YAW_LIMIT,
    "RElbowRoll": Limit(0.0349066, 1.54462, effort=1.53, velocity=7.19),
    "RWristYaw": _WRIST_LIMIT,
}
HEAD_LIMITS: dict[str, Limit] = {
    "HeadYaw": Limit(-2.08567, 2.08567, effort=1.55, velocity=8.27),
    "HeadPitch": Limit(-0.671952, 0.514872, effort=1.53, velocity=7.19),
}


def _mirror(v: Vec3) -> Vec3:
    return (v[0], -v[1], v[2])


def _same(v: Vec3) -> Vec3:
    return v


def _mirror_limit(limit: Limit) -> Limit:
    return Limit(-limit.upper, -limit.lower, limit.effort, limit.velocity)


def _arm(side: Literal["R", "L"]) -> tuple[list[Link], list[Joint]]:
    """One arm; the left one is the right one mirrored in the sagittal plane."""
    m = _mirror if side == "L" else _same
    prefix = side.lower()
    lim = {
        name[1:]: (_mirror_limit(l) if side == "L" and "Roll" in name else l)
        for name, l in RIGHT_ARM_LIMITS.items()
    }
    links = [
        Link(f"{side}Shoulder", Body("cylinder_z", (0.03, 0.04, 0), (0, 0, 0), 0.07, "grey")),
        Link(f"{side}Bicep", Body("cylinder_x", (0.026, 0.095, 0), m((0.055, -0.0075, 0)), 0.16, "white")),
        Link(f"{side}Elbow", Body("sphere", (0.022, 0, 0), (0, 0, 0), 0.07, "grey")),
        Link(f"{side}ForeArm", Body("cylinder_x", (0.022, 0.05, 0), (0.028, 0, 0), 0.08, "white")),
        Link(f"{prefix}_wrist", Body("box", (0.06, 0.04, 0.035), (0.03, 0, -0.006), 0.18, "white")),
        Link(f"{prefix}_gripper", None),
    ]
    shoulder = m(RIGHT_SHOULDER)
    joints = [
        Joint(f"{side}ShoulderPitch", TORSO_LINK, links[0].name, "revolute", shoulder, (0, 1, 0), lim["ShoulderPitch"]),
        Joint(f"{side}ShoulderRoll", links[0].name, links[1].name, "revolute", (0, 0, 0), (0, 0, 1), lim["ShoulderRoll"]),
        Joint(
            f"{side}ElbowYaw", links[1].name, links[2].name, "revolute",
            m((UPPER_ARM_LENGTH, -ELBOW_OFFSET_Y, 0)), (1, 0, 0), lim["ElbowYaw"],
        ),
        Joint(f"{side}ElbowRoll", links[2].name, links[3].name, "revolute", (0, 0, 0), (0, 0, 1), lim["ElbowRoll"]),
        Joint(f"{side}WristYaw", links[3].name, links[4].name, "revolute", (LOWER_ARM_LENGTH, 0, 0), (1, 0, 0), lim["WristYaw"]),
        Joint(f"{side}HandTip", links[4].name, links[5].name, "fixed", (HAND_OFFSET_X, 0, -HAND_OFFSET_Z)),
    ]
    return links, joints


def nao_links_and_joints() -> tuple[list[Link], list[Joint]]:
    """The whole model: torso (base), legs block, head with camera and tactile pad, two arms."""
    links = [
        Link(TORSO_LINK, Body("box", (0.10, 0.14, 0.17), (-0.005, 0, 0.04), 1.05, "white")),
        Link("legs", Body("box", (0.09, 0.13, 0.30), (0, 0, -0.19), 2.44, "grey")),
        Link("Neck", Body("cylinder_z", (0.02, 0.03, 0), (0, 0, -0.01), 0.08, "dark")),
        Link("Head", Body("sphere", (HEAD_RADIUS, 0, 0), (0, 0, HEAD_CENTRE_Z), 0.60, "white")),
        Link(CAMERA_LINK, None),
        Link(
            TACTILE_LINK,
            Body("cylinder_z", (TACTILE_PAD_RADIUS, TACTILE_PAD_THICKNESS, 0), (0, 0, 0), 0.005, "orange"),
        ),
    ]
    joints = [
        Joint("LegsFixed", TORSO_LINK, "legs", "fixed", (0, 0, 0)),
        Joint("HeadYaw", TORSO_LINK, "Neck", "revolute", (0, 0, NECK_OFFSET_Z), (0, 0, 1), HEAD_LIMITS["HeadYaw"]),
        Joint("HeadPitch", "Neck", "Head", "revolute", (0, 0, 0), (0, 1, 0), HEAD_LIMITS["HeadPitch"]),
        Joint("CameraTop", "Head", CAMERA_LINK, "fixed", CAMERA_TOP_OFFSET),
        Joint("HeadTouchFixed", "Head", TACTILE_LINK, "fixed", (0, 0, TACTILE_PAD_Z)),
    ]
    for side in ("R", "L"):
        arm_links, arm_joints = _arm(side)
        links += arm_links
        joints += arm_joints
    return links, joints


def joint_limits() -> dict[str, Limit]:
    """Limits of every revolute joint of the model, by name."""
    return {j.name: j.limit for j in nao_links_and_joints()[1] if j.limit is not None}
