"""The robot's expression reader: camera frame -> face -> crop -> Eigenfaces -> expression.

The robot learns what the third agent's expressions look like from a gallery it renders for
itself at start-up, with its own seed (the paper's robot had a labelled face set; ours draws
one). Gallery frames go through the same detector and crop as live frames, so training and
recognition see identically normalised faces.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from cil.agents.perception.detector import (
    DEFAULT_CROP,
    DEFAULT_DETECTOR,
    CropParams,
    SkinDetectorParams,
    crop_face,
    locate_face,
)
from cil.agents.perception.eigenfaces import EigenfaceClassifier
from cil.behaviours.expressions import ExpressionShape
from cil.runtime.cache import cached_arrays
from cil.sim.faces import DEFAULT_SIZE, Size, render_view


@dataclass(frozen=True)
class ExpressionParams:
    """Settings of the expression reader (defaults measured in docs/perception.md)."""

    seed: int = 1000
    per_expression: int = 150
    n_components: int = 50
    rule: str = "nearest_neighbour"
    frame_size: Size = DEFAULT_SIZE
    detector: SkinDetectorParams = DEFAULT_DETECTOR
    crop: CropParams = DEFAULT_CROP


DEFAULT_EXPRESSION_PARAMS = ExpressionParams()
#: the packages whose code renders a gallery and learns its face space (digested for the cache)
GALLERY_CODE = ("cil.agents.perception", "cil.behaviours", "cil.signals", "cil.sim")


def build_gallery(
    faces: Mapping[str, ExpressionShape],
    seed: int,
    per_expression: int,
    size: Size = DEFAULT_SIZE,
    detector: SkinDetectorParams = DEFAULT_DETECTOR,
    crop: CropParams = DEFAULT_CROP,
) -> tuple[list[np.ndarray], list[str]]:
    """`per_expression` labelled crops of each expression of ``faces`` (a lesson's, by name),
    rendered and cut out like live frames.

    A frame whose face the detector misses is replaced by a fresh one, so every expression
    gets exactly `per_expression` crops.
    """
    rng = np.random.default_rng(seed)
    crops: list[np.ndarray] = []
    labels: list[str] = []
    for expression, shape in faces.items():
        kept = 0
        while kept < per_expression:
            frame, _ = render_view(shape, rng, size)
            face = face_crop(frame, detector, crop)
            if face is not None:
                crops.append(face)
                labels.append(expression)
                kept += 1
    return crops, labels


def face_crop(frame: np.ndarray, detector: SkinDetectorParams = DEFAULT_DETECTOR,
              crop: CropParams = DEFAULT_CROP) -> np.ndarray | None:
    """The face of a BGR frame as Eigenfaces takes it, or None when the detector finds none: one
    function for the gallery, the enrolled person's frames and live frames alike."""
    face = locate_face(frame, detector)
    return None if face is None else crop_face(frame, face, crop)


class ExpressionRecogniser:
    """Detect, crop and classify: the whole expression pipeline around a trained face space.

    The face space is learned from a rendered gallery (``rendered``: the simulated third person)
    or read from a person's enrolment (``agents.perception.enrolment``); reading is the same.
    """

    def __init__(self, classifier: EigenfaceClassifier, params: ExpressionParams = DEFAULT_EXPRESSION_PARAMS) -> None:
        self.params = params
        self.classifier = classifier

    @classmethod
    def rendered(cls, faces: Mapping[str, ExpressionShape],
                 params: ExpressionParams = DEFAULT_EXPRESSION_PARAMS) -> ExpressionRecogniser:
        """Learn the expressions of ``faces`` (``Lesson.faces``: neutral and the lesson's) from a gallery
        rendered with ``params.seed``. The face space learned is kept in the cache of derived arrays
        (``cil.runtime.cache``): a later start with the same faces, parameters and code reads it."""
        def learn() -> dict[str, np.ndarray]:
            crops, labels = build_gallery(
                faces, params.seed, params.per_expression, params.frame_size, params.detector, params.crop
            )
            return EigenfaceClassifier(params.rule).train(crops, labels, params.n_components).to_arrays()

        arrays = cached_arrays("face-space", {"faces": list(faces.items()), "params": params}, learn,
                               packages=GALLERY_CODE, libraries=("numpy", "cv2"))
        return cls(EigenfaceClassifier.from_arrays(arrays), params)

    def recognise_expression(self, frame: np.ndarray) -> tuple[str | None, float]:
        """(expression, confidence in [0, 1]) of the face in a BGR frame; (None, 0.0) if no face."""
        face = face_crop(frame, self.params.detector, self.params.crop)
        if face is None:
            return None, 0.0
        return self.classifier.predict(face)
