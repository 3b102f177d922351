"""What teaching by hand shows in Rerun: the demonstrations it found and what the robot said."""

from __future__ import annotations

import rerun as rr

TIMELINE = "sim_time"


def log_said(rec: rr.RecordingStream, stamp: float, demo_id: str, text: str) -> None:
    rec.set_time(TIMELINE, duration=stamp)
    rec.log("robot/said", rr.TextLog(f"{demo_id}: {text}"))
