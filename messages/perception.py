"""A demonstration as perception cut it out of the joint stream, with the effect it perceived; and the
prompts of ``cil enrol``, which teaches perception a person's faces."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from cil.behaviours.labels import EffectLabel
from cil.runtime.schemas import Message
from cil.runtime.wire import NDArray

__all__ = ["MAX_HOLD_S", "DemonstrationEvent", "EffectLabel", "EnrolPrompt"]

#: the longest ``cil enrol`` asks for one expression, seconds
MAX_HOLD_S = 3600.0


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


class EnrolPrompt(Message):
    """``cil enrol`` asks the person before the robot's camera for an expression, now: a screen shows
    it to a person of flesh, the stand-in's scripted person shows that face. The next prompt replaces it."""

    expression: EffectLabel = Field(description="the face to show (neutral: not reacting)")
    index: int = Field(ge=1, description="its place among the lesson's expressions, from 1")
    count: int = Field(ge=1, description="how many expressions the enrolment asks for")
    hold_s: float = Field(gt=0, le=MAX_HOLD_S, description="how long, in seconds from now, the tool may take frames of it")
