"""A lesson is a file: Table I as the default, a lesson that extends it, and every mistake a user can
make in one refused before start with the file, the entry and the fix."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cil.behaviours.gestures import Gesture
from cil.behaviours.lesson import DEFAULT_LESSON_PATH, LessonError, lesson_problems, load_lesson
from cil.behaviours.reach import unreachable
from cil.runtime.config import ConfigError, load_config
from tests.support.processes import REPO

WAVE = REPO / "examples" / "lessons" / "wave.toml"
ANGER = '[[concept]]\nname = "anger"\neffect = "angry"\nresponse = "face"\nactions = ["strike_right"]\n'


def write(tmp_path: Path, text: str, name: str = "mine.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_table_i_is_the_default_lesson() -> None:
    lesson = load_lesson("table1")
    assert lesson == load_lesson(DEFAULT_LESSON_PATH)
    assert [c.name for c in lesson.concept] == ["anger", "unhappiness", "happiness", "love", "disgust"]
    assert len(lesson.actions) == 9 and lesson.touch_effect == "love"
    assert lesson.expressions == ("neutral", "angry", "unhappy", "happy", "disgusted")
    assert lesson_problems(DEFAULT_LESSON_PATH) == []


def test_a_lesson_extends_table_i_with_a_gesture_and_a_face() -> None:
    lesson = load_lesson(WAVE)
    assert lesson.actions[-1] == "wave" and lesson.concept_of("wave") == "surprise"
    assert lesson.expressions[-1] == "surprised" and lesson.face_shape("surprised").eye_opening == 1.5
    assert lesson.face_shape("surprised").nose_wrinkle is False  # what the table leaves out stays neutral
    assert lesson.gesture_of("strike_right") == load_lesson("table1").gesture_of("strike_right")
    assert lesson_problems(WAVE) == []


def test_a_concept_of_the_same_name_replaces_the_base_ones(tmp_path: Path) -> None:
    path = write(tmp_path, f'extends = "{WAVE}"\n[[concept]]\nname = "happiness"\neffect = "happy"\n'
                 'response = "face"\nactions = ["fist_up_down", "wave"]\n')
    with pytest.raises(LessonError, match=r"action 'wave' is in both concepts 'happiness' and 'surprise'"):
        load_lesson(path)
    path = write(tmp_path, 'extends = "table1"\n[[concept]]\nname = "happiness"\neffect = "happy"\nresponse = "face"\n'
                 'actions = ["fist_up_down", "wave"]\n' + WAVE.read_text().split("[gesture.wave]", 1)[1].join(
                     ["[gesture.wave]", ""]).split("[face.surprised]")[0])
    lesson = load_lesson(path)
    assert lesson.entry_for_action("wave").name == "happiness" and len(lesson.concept) == 5


@pytest.mark.parametrize("text, error", [
    (ANGER + '[[concept]]\nname = "rage"\neffect = "angry"\nresponse = "face"\nactions = ["strike_left"]\n',
     r"concept effects \['angry'\] appear more than once"),
    (ANGER, r"actions \['strike_right'\] have no gesture: add a \[gesture\.<action>\] table"),
    (ANGER.replace('"face"', '"wink"'), r"concept\[0\]\.response: Input should be 'face' or 'caress'"),
    ('extends = "table1"\n[face.neutral]\neye_opening = 0.5\n', r"\[face\.neutral\] cannot be redefined"),
    ('extends = "table1"\n[face.bored]\neye_opening = 0.5\n', r"faces \['bored'\] are shown by no concept"),
    ('extends = "table1"\n[face.angry]\neye_opening = 9\n', r"face\.angry\.eye_opening: Input should be less than"),
    ('extends = "table1"\n[face.angry]\nsmile = 1\n', r"face\.angry\.smile: Extra inputs are not permitted"),
    ('extends = "table1"\n[gesture.hit_head]\ncentre = [0.02, -0.05]\npoints = [[0, 0, 0]]\ntimes = [1]\n',
     r"gesture\.hit_head\.centre: Tuple should have at most 3 items|gesture\.hit_head\.centre\[2\]: Field required"),
    ('extends = "table1"\n[gesture.hit_head]\ncentre = [0, 0, 0]\npoints = [[0, 0, 0]]\ntimes = [-1]\n',
     r"gesture\.hit_head\.times\[0\]: Input should be greater than 0"),
    ('extends = "table1"\n[[concept]]\nname = "disgust"\neffect = "disgusted"\nresponse = "caress"\n'
     'actions = ["cut_through"]\n', r"concepts \['love', 'disgust'\] are all shown by a caress"),
    ('extends = "mine.toml"\n', r"extends: 'mine.toml' extends this lesson again \(a cycle\)"),
    ('extends = 3\n', r"extends: give the lesson it adds to"),
    ('[[concept]\n', r"not valid TOML"),
    (ANGER.replace('effect = "angry"', 'effect = "Very Angry"'), r"concept\[0\]\.effect: String should match pattern"),
    (ANGER.replace('effect = "angry"', 'effect = "neutral"'), r"effect 'neutral' is the third person's face when it"),
])
def test_every_mistake_is_named_with_its_entry(tmp_path: Path, text: str, error: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(LessonError, match=error) as info:
        load_lesson(path)
    assert str(info.value).startswith(f"{path}: ")
    (problem,) = lesson_problems(path)
    assert problem.field == "lesson" and problem.what == str(info.value) and "table1" in problem.fix


def test_a_gesture_beyond_the_arm_is_refused_and_the_widest_variation_counts() -> None:
    table_i = load_lesson("table1")
    assert all(unreachable(g, table_i.variation) == () for g in table_i.gesture.values())
    # across the chest to the left: the shoulder roll stops at 0.31 rad, the hand cannot get there
    across = Gesture(centre=(0.12, 0.10, 0.15), points=((0, 0.05, 0), (0, -0.05, 0)), times=(0.8, 0.5))
    assert "more than 25 mm from anything the arm reaches" in unreachable(across, table_i.variation)[0]
    # in centimetres by mistake
    far = Gesture(centre=(13, -11, 11), points=((0, 5, 0),), times=(1.0,))
    assert re.match(r"a keyframe lies 1\d\.\d{3} m from the shoulder, the arm reaches 0\.220 m", unreachable(far, table_i.variation)[0])
    # strike_left within the teacher's variation reaches; twice that variation (the conditions grid's x2) does not
    strike_left = table_i.gesture_of("strike_left")
    assert unreachable(strike_left, table_i.variation.scaled(2.0))


def test_shared_gives_the_lesson_to_every_agent_once_and_says_its_problem_once(tmp_path: Path) -> None:
    bad = write(tmp_path, ANGER)
    config = write(tmp_path, f'[shared]\nlesson = "{bad}"\n'
                   '[[agents]]\nname = "lesson"\nclass = "cil.agents.lesson.agent:LessonAgent"\n'
                   '[[agents]]\nname = "responder"\nclass = "cil.agents.responder.agent:ResponderAgent"\n'
                   '[[agents]]\nname = "evaluator"\nclass = "cil.agents.evaluator.agent:EvaluatorAgent"\n'
                   'params = { lesson = "table1" }\n', "system.toml")
    with pytest.raises(ConfigError) as info:
        load_config(config)
    first, *lines = str(info.value).splitlines()
    assert first == f"{config}: 1 problem(s) found before start"
    assert lines[0].startswith(f"  shared.lesson: {bad}: actions ['strike_right'] have no gesture"), lines
    good = load_config(config, {"shared.lesson": str(WAVE)})
    assert [a.params["lesson"] for a in good.agents] == [str(WAVE), str(WAVE), "table1"]  # its own value kept
    with pytest.raises(ConfigError, match=r"shared: \['lessons'\] are fields of no agent's params here"):
        load_config(config, {"shared": {"lessons": "table1"}})
