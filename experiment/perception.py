"""Offline figures of the perception cores, for tests and `benchmarks/perception.py`.

Held-out data always comes from seeds other than the ones the recognisers trained on (the
defaults below differ from `ExpressionParams.seed` and `ActionRecognitionParams.seed`), so the
figures measure generalisation to new faces and new demonstrations, not memory.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from cil.agents.perception.detector import Box, detect_face
from cil.agents.perception.expression import ExpressionRecogniser
from cil.sim.action_recognition import ActionRecogniser
from cil.behaviours.dataset import DemoDataset
from cil.behaviours.expressions import ExpressionShape
from cil.behaviours.lesson import Lesson
from cil.sim.faces import DEFAULT_SIZE, Size, render_view
from cil.sim.recording import record_dataset

HELD_OUT_FACE_SEED = 7
HELD_OUT_DEMO_SEED = 5
MIN_IOU = 0.5


@dataclass(frozen=True)
class HeldOutView:
    expression: str
    frame: np.ndarray
    box: Box


def held_out_views(faces: Mapping[str, ExpressionShape], n_frames: int, seed: int = HELD_OUT_FACE_SEED,
                   size: Size = DEFAULT_SIZE) -> Iterator[HeldOutView]:
    """`n_frames` rendered frames, the expressions of ``faces`` (a lesson's) in turn, with their true labels and boxes."""
    rng = np.random.default_rng(seed)
    names = list(faces)
    for k in range(n_frames):
        expression = names[k % len(names)]
        frame, box = render_view(faces[expression], rng, size)
        yield HeldOutView(expression, frame, box)


def box_iou(a: Box, b: Box) -> float:
    """Intersection over union of two (x, y, w, h) boxes."""
    ix = max(0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / float(a[2] * a[3] + b[2] * b[3] - inter)


def detection_recall(views: list[HeldOutView], min_iou: float = MIN_IOU) -> float:
    """Fraction of frames whose detected box overlaps the true one by at least `min_iou`."""
    hits = 0
    for view in views:
        found = detect_face(view.frame)
        hits += found is not None and box_iou(found, view.box) >= min_iou
    return hits / len(views)


def expression_accuracy(recogniser: ExpressionRecogniser, views: list[HeldOutView]) -> float:
    """Fraction of frames whose expression the full pipeline (detect, crop, classify) names."""
    correct = sum(recogniser.recognise_expression(v.frame)[0] == v.expression for v in views)
    return correct / len(views)


def frames_per_s(recogniser: ExpressionRecogniser, views: list[HeldOutView]) -> float:
    """Throughput of detect + crop + Eigenfaces on one core (rendering excluded)."""
    start = time.perf_counter()
    for view in views:
        recogniser.recognise_expression(view.frame)
    return len(views) / (time.perf_counter() - start)


def held_out_demos(per_action: int, seed: int = HELD_OUT_DEMO_SEED, lesson: Lesson | None = None) -> DemoDataset:
    """Demonstrations of the lesson (default Table I) recorded the teacher's way (``sim.recording``),
    with their true actions."""
    return record_dataset(per_action=per_action, seed=seed, lesson=lesson)


def action_accuracy(recogniser: ActionRecogniser, demos: DemoDataset) -> float:
    """Fraction of demonstrations whose action the third agent names."""
    correct = sum(recogniser.recognise(seq)[0] == action for seq, action in zip(demos.sequences, demos.action))
    return correct / len(demos)


def recognition_ms(recogniser: ActionRecogniser, demos: DemoDataset) -> float:
    """Mean wall time, milliseconds, of classifying one demonstration against all templates."""
    start = time.perf_counter()
    for seq in demos.sequences:
        recogniser.recognise(seq)
    return (time.perf_counter() - start) * 1e3 / len(demos)
