"""The robot's expression reader on held-out frames: detect, crop, Eigenfaces, end to end."""

from __future__ import annotations

import numpy as np
import pytest

from cil.experiment.perception import expression_accuracy, frames_per_s, held_out_views
from cil.agents.perception.expression import DEFAULT_EXPRESSION_PARAMS, ExpressionRecogniser
from cil.behaviours.lesson import default_lesson

FACES = default_lesson().faces

pytestmark = pytest.mark.slow

HELD_OUT_SEED = 7
assert HELD_OUT_SEED != DEFAULT_EXPRESSION_PARAMS.seed


@pytest.fixture(scope="module")
def recogniser() -> ExpressionRecogniser:
    return ExpressionRecogniser.rendered(FACES)


def test_expression_accuracy_on_1000_held_out_frames(recogniser: ExpressionRecogniser) -> None:
    views = list(held_out_views(FACES, 1000, seed=HELD_OUT_SEED, size=(160, 120)))
    accuracy = expression_accuracy(recogniser, views)
    print(f"expression accuracy, 1000 held-out 160x120 frames: {accuracy:.4f}")
    print(f"detect + crop + Eigenfaces: {frames_per_s(recogniser, views[:300]):.0f} frames/s")
    assert accuracy >= 0.99


def test_gallery_at_160x120_reads_320x240_frames(recogniser: ExpressionRecogniser) -> None:
    views = list(held_out_views(FACES, 200, seed=HELD_OUT_SEED + 1, size=(320, 240)))
    accuracy = expression_accuracy(recogniser, views)
    print(f"expression accuracy, 200 held-out 320x240 frames: {accuracy:.4f}")
    assert accuracy >= 0.99


def test_confidence_is_in_unit_interval_and_no_face_gives_none(recogniser: ExpressionRecogniser) -> None:
    for view in held_out_views(FACES, 20, seed=HELD_OUT_SEED + 2):
        _, confidence = recogniser.recognise_expression(view.frame)
        assert 0.0 <= confidence <= 1.0
    assert recogniser.recognise_expression(np.full((120, 160, 3), 128, np.uint8)) == (None, 0.0)
