"""Enrolment's core (agents/perception/enrolment.py) and perception's `faces` param: frames through the
detector and crop into a file, read back as it was written; what is refused, and how it is named."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest

from cil.agents.lesson.agent import LessonAgent
from cil.agents.perception.agent import PerceptionAgent, PerceptionParams
from cil.agents.perception.eigenfaces import EigenfaceClassifier
from cil.agents.perception.enrolment import (FORMAT_VERSION, EnrolmentError, enrol, enrolment_problems,
                                             load_enrolment, save_enrolment)
from cil.agents.perception.expression import ExpressionRecogniser
from cil.behaviours.lesson import default_lesson
from cil.runtime.config import ConfigError, load_config
from cil.sim.faces import render_view
from cil.testing import Agents

LESSON = default_lesson()
SIZE = (160, 120)


def frames(expressions: tuple[str, ...], n: int, seed: int = 0) -> dict[str, list[np.ndarray]]:
    rng = np.random.default_rng(seed)
    return {e: [render_view(LESSON.face_shape(e), rng, SIZE)[0] for _ in range(n)] for e in expressions}


@pytest.fixture(scope="module")
def enrolled(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Every face of Table I, 12 frames each, written as cil enrol writes it."""
    path = tmp_path_factory.mktemp("enrolment") / "person.npz"
    save_enrolment(path, enrol(frames(LESSON.expressions, 12), "table1", min_frames=12, n_components=20))
    return path


def test_a_written_enrolment_reads_back_as_it_was_and_reads_faces(enrolled: Path) -> None:
    enrolment = load_enrolment(enrolled)
    assert enrolment.expressions == LESSON.expressions and enrolment.lesson == "table1"
    assert enrolment.frames == dict.fromkeys(LESSON.expressions, 12) and enrolment.crop_size == 48
    with np.load(enrolled) as data:
        assert int(data["format_version"]) == FORMAT_VERSION
        assert list(data["expressions"]) == list(LESSON.expressions)
    again = enrol(frames(LESSON.expressions, 12), "table1", min_frames=12, n_components=20).classifier
    probe = frames(LESSON.expressions, 4, seed=9)
    crops = [f for shown in probe.values() for f in shown]
    recogniser, fresh = ExpressionRecogniser(enrolment.classifier), ExpressionRecogniser(again)
    assert [recogniser.recognise_expression(f) for f in crops] == [fresh.recognise_expression(f) for f in crops]
    right = [recogniser.recognise_expression(f)[0] == e for e, shown in probe.items() for f in shown]
    assert np.mean(right) >= 0.8  # 12 frames each is little; cil enrol keeps 40 (tests/test_ros2_enrol.py)


def test_an_expression_with_too_few_frames_with_a_face_is_refused_by_name_and_count() -> None:
    shown = frames(("neutral", "happy"), 6)
    blank = np.full((SIZE[1], SIZE[0], 3), 128, np.uint8)  # grey: no face in it
    shown["happy"] = shown["happy"][:2] + [blank] * 4
    with pytest.raises(EnrolmentError, match=r"^expression 'happy': a face was found in 2 frames, 5 are needed: show "
                       r"it longer, or nearer and facing the camera$"):
        enrol(shown, "table1", min_frames=5, n_components=3)


def test_one_expression_too_many_components_or_frames_all_alike_are_refused() -> None:
    with pytest.raises(EnrolmentError, match=r"at least 2 expressions to tell apart, got \['happy'\]"):
        enrol(frames(("happy",), 3), "table1", min_frames=3)
    with pytest.raises(EnrolmentError, match=r"n_components 50 must be in \[1, 5\] for 6 frames: keep more frames"):
        enrol(frames(("neutral", "happy"), 3), "table1", min_frames=3, n_components=50)
    same = {e: shown[:1] * 4 for e, shown in frames(("neutral", "happy"), 1).items()}  # one picture each, again
    with pytest.raises(EnrolmentError, match=r"the gallery spans fewer than 3 dimensions \(8 frames\): keep more "
                       r"varied frames \(the person moving a little\), or ask for fewer components"):
        enrol(same, "table1", min_frames=4, n_components=3)


def test_a_file_that_is_missing_not_an_enrolment_or_of_another_version_is_refused_naming_it(tmp_path: Path,
                                                                                           enrolled: Path) -> None:
    with pytest.raises(EnrolmentError, match=r"nowhere\.npz: no such file"):
        load_enrolment(tmp_path / "nowhere.npz")
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(EnrolmentError, match=r"text\.npz: not an enrolment file \(\.npz\)"):
        load_enrolment(tmp_path / "text.npz")
    with np.load(enrolled) as data:
        arrays = dict(data)
    np.savez(tmp_path / "old.npz", **{**arrays, "format_version": np.array(0)})
    with pytest.raises(EnrolmentError, match=r"old\.npz: format version 0, this cil reads 1"):
        load_enrolment(tmp_path / "old.npz")
    np.savez(tmp_path / "cut.npz", **{k: v for k, v in arrays.items() if k != "classifier_points"})
    with pytest.raises(EnrolmentError, match=r"cut\.npz: its classifier: missing arrays \['points'\]"):
        load_enrolment(tmp_path / "cut.npz")


def test_a_classifier_kept_as_arrays_predicts_as_it_did() -> None:
    rng = np.random.default_rng(0)
    crops = [rng.normal(k, 1.0, (8, 8)) for k in (0, 3) for _ in range(10)]
    model = EigenfaceClassifier().train(crops, ["a"] * 10 + ["b"] * 10, 4)
    again = EigenfaceClassifier.from_arrays(model.to_arrays())
    assert [again.predict(c) for c in crops] == [model.predict(c) for c in crops]
    with pytest.raises(ValueError, match="inconsistent shapes"):
        EigenfaceClassifier.from_arrays({**model.to_arrays(), "mean": np.zeros(3)})


def test_perceptions_check_names_the_file_the_field_and_the_fix(tmp_path: Path, enrolled: Path) -> None:
    assert PerceptionAgent.check(PerceptionParams(faces=enrolled, lesson=Path("table1"))) == []
    missing = PerceptionAgent.check(PerceptionParams(faces=tmp_path / "nobody.npz", lesson=Path("table1")))
    assert [(p.field, p.what) for p in missing] == [("faces", f"{tmp_path / 'nobody.npz'}: no such file")]
    assert missing[0].fix.startswith("enrol the person again for this lesson (cil enrol --connect ENDPOINT --out FILE")
    partial = tmp_path / "partial.npz"
    save_enrolment(partial, enrol(frames(("neutral", "happy"), 6), "mine.toml", min_frames=6, n_components=5))
    lacking = PerceptionAgent.check(PerceptionParams(faces=partial, lesson=Path("table1")))
    assert [p.what for p in lacking] == [
        f"{partial}: enrolled ['neutral', 'happy'] (lesson mine.toml), and the lesson's faces "
        f"{list(LESSON.expressions)} need ['angry', 'unhappy', 'disgusted'] too"]
    assert enrolment_problems(partial, ("neutral", "happy")) == []  # without a lesson file: readable is all


def test_cil_launch_check_refuses_a_perception_without_its_enrolment(tmp_path: Path) -> None:
    path = tmp_path / "system.toml"
    path.write_text('[shared]\nlesson = "table1"\n\n[[agents]]\nname = "perception"\n'
                    'class = "cil.agents.perception.agent:PerceptionAgent"\nparams = { faces = "gone.npz" }\n')
    with pytest.raises(ConfigError, match=r"agents\[0\] \(perception\)\.params\.faces: gone\.npz: no such file\n"
                       r"    fix: enrol the person again"):
        load_config(path)


async def test_a_live_perception_reads_by_the_enrolment_and_refuses_one_the_served_lesson_outgrows(
        agents: Agents, enrolled: Path, tmp_path: Path) -> None:
    """Given no lesson file, perception learns the lesson from the bus in its setup, and only then can
    tell that an enrolment lacks some of its faces."""
    await agents.start(LessonAgent, "lesson", {"lesson": "table1"})
    perception = await agents.start(PerceptionAgent, "perception", {"faces": str(enrolled)})
    assert perception.expressions.classifier.labels_ == tuple(sorted(LESSON.expressions))
    # rendering and training off the loop the agents share with the test
    views = [f for shown in (await asyncio.to_thread(frames, LESSON.expressions, 2, 5)).values() for f in shown]
    by_file = ExpressionRecogniser(load_enrolment(enrolled).classifier)
    assert [perception.expressions.recognise_expression(f) for f in views] == [by_file.recognise_expression(f)
                                                                               for f in views]
    partial = tmp_path / "partial.npz"
    await asyncio.to_thread(lambda: save_enrolment(partial, enrol(frames(("neutral", "happy"), 6), "mine.toml",
                                                                  min_frames=6, n_components=5)))
    with pytest.raises(ValueError, match=r"perception\.params\.faces: .*partial\.npz: enrolled \['neutral', 'happy'\] "
                       r"\(lesson mine\.toml\), and the lesson's faces .* need \['angry', 'unhappy', 'disgusted'\] too"):
        await agents.start(PerceptionAgent, "perception2", {"faces": str(partial)})
