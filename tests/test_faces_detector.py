"""The robot finds the face by itself, wherever and however big the renderer puts it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cil.agents.perception.detector import FaceLocation, crop_face, detect_face, locate_face
from cil.behaviours.lesson import default_lesson
from cil.experiment.perception import MIN_IOU, box_iou, detection_recall, held_out_views
from cil.sim.faces import DEFAULT_VARIATION, render_scene
from tests.test_faces_renderer import SIZES, extreme_scenes

FACES = default_lesson().faces


@pytest.mark.parametrize("size", SIZES)
def test_detector_finds_the_face_at_every_extreme_pose(size: tuple[int, int]) -> None:
    worst = 1.0
    for scene in extreme_scenes(size):
        frame, truth = render_scene(scene)
        found = detect_face(frame)
        assert found is not None, scene.pose
        worst = min(worst, box_iou(found, truth))
        assert box_iou(found, truth) >= MIN_IOU, (scene.pose, found, truth)
    print(f"{size}: worst IoU over {len(extreme_scenes(size))} extreme scenes {worst:.3f}")


HARSH_LIGHTING = {
    "dark skin, dim, steep gradient": dict(skin_tone=1.0, brightness=0.7),
    "light skin, bright, steep gradient": dict(skin_tone=0.0, brightness=1.15),
}


@pytest.mark.parametrize("case", HARSH_LIGHTING)
def test_detector_survives_the_harshest_lighting_at_extreme_poses(case: str) -> None:
    v = DEFAULT_VARIATION
    settings = HARSH_LIGHTING[case]
    for scene in extreme_scenes((160, 120))[:16]:
        for angle in (0.0, 90.0, 180.0, 270.0):
            lighting = replace(
                scene.lighting, brightness=settings["brightness"], gradient=v.gradient[1],
                gradient_angle_deg=angle, face_light=v.face_light[1], face_light_angle_deg=angle,
                noise_sigma=v.noise_sigma[1],
            )
            harsh = replace(
                scene, lighting=lighting, identity=replace(scene.identity, skin_tone=settings["skin_tone"])
            )
            frame, truth = render_scene(harsh)
            found = detect_face(frame)
            assert found is not None and box_iou(found, truth) >= MIN_IOU, (harsh.pose, angle, found, truth)


@pytest.mark.parametrize("size", SIZES)
def test_detector_recall_on_random_frames(size: tuple[int, int]) -> None:
    views = list(held_out_views(FACES, 200, seed=11, size=size))
    recall = detection_recall(views)
    print(f"{size}: recall at IoU >= {MIN_IOU}: {recall:.3f}")
    assert recall == 1.0


def test_no_face_in_an_empty_grey_frame() -> None:
    frame = np.full((120, 160, 3), 128, np.uint8)
    frame = np.clip(frame + np.random.default_rng(0).normal(0, 5, frame.shape), 0, 255).astype(np.uint8)
    assert detect_face(frame) is None and locate_face(frame) is None


@pytest.mark.parametrize("roll", [-18.0, -7.0, 0.0, 9.0, 18.0])
def test_roll_is_recovered(roll: float) -> None:
    scene = extreme_scenes((160, 120))[0]
    scene = replace(scene, pose=replace(scene.pose, x=0.5, y=0.5, scale=0.6, roll_deg=roll))
    face = locate_face(render_scene(scene)[0])
    assert face is not None and abs(face.roll_deg - roll) < 3.0


def test_crop_is_normalised_and_ignores_exposure() -> None:
    frame = next(iter(held_out_views(FACES, 1, seed=4))).frame
    face = locate_face(frame)
    assert face is not None
    crop = crop_face(frame, face)
    assert crop.shape == (48, 48) and crop.dtype == np.float32
    inside = crop != 0
    assert abs(float(crop[inside].mean())) < 1e-3 and abs(float(crop[inside].std()) - 1.0) < 1e-3
    darker = crop_face((frame * 0.6).astype(np.uint8), face)
    assert np.corrcoef(crop.ravel(), darker.ravel())[0, 1] > 0.98


def test_crop_from_a_plain_box_and_bad_box() -> None:
    frame = next(iter(held_out_views(FACES, 1, seed=4))).frame
    box = detect_face(frame)
    assert box is not None
    assert crop_face(frame, box).shape == (48, 48)
    assert FaceLocation.from_box(box).roll_deg == 0.0
    with pytest.raises(ValueError, match="positive size"):
        crop_face(frame, (10, 10, 0, 5))
