"""What the third agent did after seeing the robot's arm move."""

from __future__ import annotations

from typing import Literal

from cil.runtime.schemas import Message


class Reaction(Message):
    """What the third agent did after seeing the robot's arm move."""

    motion_id: str
    kind: Literal["face", "caress", "none"]
    expression: str = "neutral"
