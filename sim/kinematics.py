"""Where the robot's right hand is, from its four perceived joint angles.

The third agent judges a gesture by where the hand goes, not by how the arm's joints got it
there. That matters: the NAO arm is redundant and the teacher's guidance sometimes pushes it
onto another joint-space branch (shoulder roll saturated, pitch swung the other way) for the
same hand path. A DTW over joint angles took such a strike_right for another action (1 of 270
held-out demonstrations, seeds 5 and 6; 2-3 of 270 before the gestures' latest IK revision);
the same DTW over hand positions got all 270 right, with a wider margin.

Forward kinematics of NAO's right arm (axes and offsets from ``sim.nao_model``):
torso -> shoulder offset -> Ry(RShoulderPitch) Rz(RShoulderRoll) -> upper arm and elbow offset
-> Rx(RElbowYaw) Rz(RElbowRoll) -> lower arm -> hand offset, the wrist held at zero yaw (the
teacher does not twist it, and its 12 mm effect is not perceived). Vectorised over frames.
"""

from __future__ import annotations

import numpy as np

from cil.sim.nao_model import (
    ELBOW_OFFSET_Y,
    HAND_OFFSET_X,
    HAND_OFFSET_Z,
    LOWER_ARM_LENGTH,
    PERCEIVED_JOINTS,
    RIGHT_SHOULDER,
    UPPER_ARM_LENGTH,
)

_ELBOW_FROM_SHOULDER = np.array([UPPER_ARM_LENGTH, -ELBOW_OFFSET_Y, 0.0])
_TIP_FROM_ELBOW = np.array([LOWER_ARM_LENGTH + HAND_OFFSET_X, 0.0, -HAND_OFFSET_Z])


def _rotations(angles: np.ndarray, axis: str) -> np.ndarray:
    """(T, 3, 3) rotation matrices about a principal axis."""
    c, s = np.cos(angles), np.sin(angles)
    one, zero = np.ones_like(angles), np.zeros_like(angles)
    rows = {
        "x": ((one, zero, zero), (zero, c, -s), (zero, s, c)),
        "y": ((c, zero, s), (zero, one, zero), (-s, zero, c)),
        "z": ((c, -s, zero), (s, c, zero), (zero, zero, one)),
    }[axis]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def arm_points(joint_angles: np.ndarray) -> np.ndarray:
    """Shoulder, elbow and hand-tip positions (T, 3, 3), metres in the torso frame."""
    q = np.asarray(joint_angles, dtype=float)
    if q.ndim != 2 or q.shape[1] != len(PERCEIVED_JOINTS):
        raise ValueError(f"joint_angles must have shape (T, {len(PERCEIVED_JOINTS)}), got {q.shape}")
    upper = _rotations(q[:, 0], "y") @ _rotations(q[:, 1], "z")
    lower = upper @ _rotations(q[:, 2], "x") @ _rotations(q[:, 3], "z")
    shoulder = np.broadcast_to(np.asarray(RIGHT_SHOULDER, dtype=float), (len(q), 3))
    elbow = shoulder + upper @ _ELBOW_FROM_SHOULDER
    return np.stack([shoulder, elbow, elbow + lower @ _TIP_FROM_ELBOW], axis=1)


def hand_positions(joint_angles: np.ndarray) -> np.ndarray:
    """Hand-tip positions (T, 3), metres in the torso frame, of joint angles (T, 4), radians."""
    return arm_points(joint_angles)[:, 2]
