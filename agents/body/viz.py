"""What the body shows in Rerun: the right arm in 3-D and its joint curves, on ``sim_time``."""

from __future__ import annotations

import numpy as np
import rerun as rr

from sim.kinematics import arm_points

TIMELINE = "sim_time"


def log_joint_state(rec: rr.RecordingStream, stamp: float, names: tuple[str, ...], angles: np.ndarray,
                    hand: np.ndarray) -> None:
    rec.set_time(TIMELINE, duration=stamp)
    for name, angle in zip(names, angles):
        rec.log(f"body/joints/{name}", rr.Scalars(float(angle)))
    rec.log("body/arm", rr.LineStrips3D([arm_points(angles[None, :])[0]], radii=0.008))
    rec.log("body/hand", rr.Points3D([hand], radii=0.012))


def log_camera(rec: rr.RecordingStream, stamp: float, bgr: np.ndarray) -> None:
    rec.set_time(TIMELINE, duration=stamp)
    rec.log("body/head_camera", rr.Image(bgr, color_model="BGR"))
