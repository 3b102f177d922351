"""A facial expression as parameters of the face model the third agent's renderer draws.

An expression moves brows, eyes, mouth and nose away from the neutral face; its fields default to
the neutral face, so a lesson's ``[face.<expression>]`` table names only what the expression
changes. The renderer (``sim.faces``) draws any shape; perception learns whichever expressions
the lesson names. Kept apart from the renderer so that a lesson is checked without OpenCV.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

#: The third agent's face when it is not reacting; every lesson has it.
NEUTRAL = "neutral"


class ExpressionShape(BaseModel):
    """How an expression moves the features, in face units (face semi-height = 1).

    Brow angles are positive when the inner (nose-side) end is lower than the outer end.
    Mouth curve is the rise of the corners above the centre (positive = smile).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    brow_angle_deg: float = Field(default=0.0, ge=-45, le=45)
    brow_arch: float = Field(default=0.03, ge=-0.15, le=0.15)
    brow_lift: float = Field(default=0.0, ge=-0.15, le=0.15)
    brow_asymmetry_deg: float = Field(default=0.0, ge=-45, le=45,
                                      description="extra angle on the face's left brow only (disgust raises one side)")
    eye_opening: float = Field(default=1.0, ge=0.1, le=1.6)
    mouth_curve: float = Field(default=0.0, ge=-0.3, le=0.3)
    mouth_open: float = Field(default=0.0, ge=0.0, le=0.4)
    mouth_tilt: float = Field(default=0.0, ge=-0.3, le=0.3,
                              description="rise of the face's left mouth corner over its right (disgust's sneer)")
    mouth_stretch: float = Field(default=1.0, ge=0.5, le=1.6,
                                 description="scale of the mouth's half-width relative to the identity's")
    nose_wrinkle: bool = False


NEUTRAL_SHAPE = ExpressionShape()
