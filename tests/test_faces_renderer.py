"""The third agent's rendered face: deterministic, in frame, and different per expression."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cil.behaviours.expressions import NEUTRAL_SHAPE
from cil.behaviours.lesson import default_lesson
from cil.sim.faces import (
    DEFAULT_VARIATION,
    FaceScene,
    draw_scene,
    render_scene,
    render_view,
)

SIZES = [(160, 120), (320, 240)]
FACES = default_lesson().faces
EXPRESSIONS = tuple(FACES)


def test_the_lessons_faces_are_neutral_and_table_is_in_order() -> None:
    assert EXPRESSIONS == ("neutral", "angry", "unhappy", "happy", "disgusted")
    assert FACES["neutral"] == NEUTRAL_SHAPE


@pytest.mark.parametrize("size", SIZES)
def test_frame_is_bgr_uint8_of_requested_size(size: tuple[int, int]) -> None:
    frame, box = render_view(FACES["happy"], np.random.default_rng(0), size)
    assert frame.shape == (size[1], size[0], 3) and frame.dtype == np.uint8
    x, y, w, h = box
    assert 0 <= x and 0 <= y and x + w <= size[0] and y + h <= size[1]


def test_same_seed_same_frame_other_seed_other_frame() -> None:
    a, box_a = render_view(FACES["angry"], np.random.default_rng(5))
    b, box_b = render_view(FACES["angry"], np.random.default_rng(5))
    c, _ = render_view(FACES["angry"], np.random.default_rng(6))
    assert np.array_equal(a, b) and box_a == box_b
    assert not np.array_equal(a, c)


def test_expression_alone_changes_the_face() -> None:
    scene = draw_scene(FACES["neutral"], np.random.default_rng(1))
    frames = [render_scene(replace(scene, shape=FACES[e]))[0].astype(int) for e in EXPRESSIONS]
    for i in range(len(frames)):
        for j in range(i + 1, len(frames)):
            assert np.abs(frames[i] - frames[j]).sum() > 0, (EXPRESSIONS[i], EXPRESSIONS[j])


def test_face_is_not_always_centred() -> None:
    rng = np.random.default_rng(2)
    centres = np.array([[x + w / 2, y + h / 2] for x, y, w, h in (render_view(FACES["neutral"], rng)[1] for _ in range(40))])
    assert np.ptp(centres[:, 0]) > 40 and np.ptp(centres[:, 1]) > 15


def extreme_scenes(size: tuple[int, int]) -> list[FaceScene]:
    """Every corner of position x scale x roll, for each expression."""
    v = DEFAULT_VARIATION
    base = draw_scene(FACES["neutral"], np.random.default_rng(3), size)
    scenes = []
    for expression in EXPRESSIONS:
        for x in v.position:
            for y in v.position:
                for scale in v.scale:
                    for roll in v.roll_deg:
                        pose = replace(base.pose, x=x, y=y, scale=scale, roll_deg=roll)
                        scenes.append(replace(base, shape=FACES[expression], pose=pose))
    return scenes


@pytest.mark.parametrize("size", SIZES)
def test_extreme_poses_keep_the_whole_face_in_frame(size: tuple[int, int]) -> None:
    for scene in extreme_scenes(size):
        _, (x, y, w, h) = render_scene(scene)
        assert 0 <= x and 0 <= y and x + w <= size[0] and y + h <= size[1], scene.pose


def test_unknown_expression_is_named() -> None:
    with pytest.raises(KeyError, match="unknown expression 'bored'"):
        default_lesson().face_shape("bored")
