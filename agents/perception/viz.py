"""What perception shows in Rerun: the frames it reads, the face crops, what it recognised."""

from __future__ import annotations

import numpy as np
import rerun as rr

from cil.agents.perception.detector import crop_face, locate_face

TIMELINE = "sim_time"


def log_view(rec: rr.RecordingStream, stamp: float, bgr: np.ndarray, expression: str | None,
             confidence: float) -> None:
    rec.set_time(TIMELINE, duration=stamp)
    rec.log("perception/view", rr.Image(bgr, color_model="BGR"))
    face = locate_face(bgr)
    if face is not None:
        crop = crop_face(bgr, face)
        span = float(crop.max() - crop.min()) or 1.0
        rec.log("perception/crop", rr.Image(((crop - crop.min()) / span * 255).astype(np.uint8)))
    rec.log("perception/expression", rr.TextLog(f"{expression} ({confidence:.2f})"))


def log_demonstration(rec: rr.RecordingStream, stamp: float, demo_id: str, effect: str | None,
                      confidence: float, frames: int) -> None:
    rec.set_time(TIMELINE, duration=stamp)
    rec.log("perception/demonstrations", rr.TextLog(f"{demo_id}: {frames} frames, effect {effect} ({confidence:.2f})"))
