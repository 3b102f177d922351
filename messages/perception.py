"""A demonstration as perception cut it out of the joint stream, with the effect it perceived."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from cil.behaviours.labels import EffectLabel
from cil.runtime.schemas import Message
from cil.runtime.wire import NDArray

__all__ = ["DemonstrationEvent", "EffectLabel"]


class DemonstrationEvent(Message):
    """A segmented demonstration with its perceived effect: what the memory learns from."""

    demo_id: str
    source: Literal["teacher", "self"]
    episode: str = "default"
    learn: bool = Field(default=True, description="false: recognise only (held out, or the robot's own motion)")
    sequence: NDArray = Field(description="(T, D) float joint angles, rad")
    joints: tuple[str, ...]
    effect: EffectLabel | None = Field(description="recognised effect label, None when unknown")
    confidence: float = Field(ge=0, le=1)
    stamp_begin: float
    stamp_end: float
