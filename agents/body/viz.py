"""What the body shows in Rerun: the NAO itself, moving, and its joint curves, on ``sim_time``.

The robot's own model (``sim/nao.urdf``) is logged once, under ``body/nao``; then every logged
joint state sets each measured joint's transform (``body/transforms/<joint>``, from the URDF's
joint origin and the measured angle), so the teacher's demonstrations and the robot's
regenerated motions play on the model itself. Time is the body's clock (the state's stamp).
"""

from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.urdf as rru

from cil.sim.urdf import URDF_PATH

TIMELINE = "sim_time"
MODEL_PREFIX = "body"  # the URDF's robot name follows: body/nao/...
TRANSFORMS = "body/transforms"


class BodyView:
    """The body's Rerun stream: the URDF model logged once, joint transforms per state."""

    def __init__(self, rec: rr.RecordingStream, names: tuple[str, ...]) -> None:
        self.rec = rec
        tree = rru.UrdfTree.from_file_path(URDF_PATH, entity_path_prefix=MODEL_PREFIX)
        tree.log_urdf_to_recording(rec)
        self.names = names
        self.joints = [tree.get_joint_by_name(name) for name in names]
        missing = [n for n, j in zip(names, self.joints) if j is None]
        if missing:
            raise ValueError(f"{URDF_PATH}: no joint {missing}")

    def log_joint_state(self, stamp: float, angles: np.ndarray, hand: np.ndarray) -> None:
        rec = self.rec
        rec.set_time(TIMELINE, duration=stamp)
        for name, joint, angle in zip(self.names, self.joints, angles):
            rec.log(f"body/joints/{name}", rr.Scalars(float(angle)))
            rec.log(f"{TRANSFORMS}/{name}", joint.compute_transform(float(angle), clamp=False))
        rec.log("body/hand", rr.Points3D([hand], radii=0.012))

    def log_camera(self, stamp: float, bgr: np.ndarray) -> None:
        self.rec.set_time(TIMELINE, duration=stamp)
        self.rec.log("body/head_camera", rr.Image(bgr, color_model="BGR"))
