"""Finding a person's demonstrations on the robot's own senses (signals.hand_demonstrations), and
what teaching by hand marks and says (agents.hand_teaching.core): pure, no Zenoh."""

from __future__ import annotations

import numpy as np
import pytest

from cil.agents.hand_teaching.core import HandLesson, utterance
from cil.behaviours.gestures import draw_variation
from cil.behaviours.ids import episode_demo_id
from cil.behaviours.lesson import load_lesson
from cil.messages import RecognitionScore, TeachingSession
from cil.signals.hand_demonstrations import Boundary, ButtonRule, StillnessParams, StillnessRule
from cil.sim.nao import NaoSim, SimConfig
from cil.sim.recording import demo_rng, record_demonstration

LESSON = load_lesson()
DT = 0.02  # 50 Hz, the robot's rate


def _feed(rule: StillnessRule, t: float, rows: np.ndarray, rng: np.random.Generator) -> tuple[float, list[Boundary]]:
    """Feed ``rows`` with an encoder's jitter (3 mrad), one per period after ``t``."""
    found: list[Boundary] = []
    for row in rows:
        t += DT
        found += rule.feed(t, row + rng.normal(0.0, 0.003, row.shape))
    return t, found


def test_stillness_finds_every_gesture_of_the_lesson_between_rests_and_nothing_else() -> None:
    """Three demonstrations of each of Table I's nine actions, as the arm measured them, with the
    arm resting 2 s between (where the next begins, a person has put the hand): 27 found, each
    beginning at its first frame and ending at most 0.45 s before its last, never after (a
    gesture slowing to its end is still a little before it, and the end is back-dated so that a
    reaction as the arm stops follows it)."""
    sim, rng, rule = NaoSim(SimConfig()), np.random.default_rng(0), StillnessRule()
    t, found, truth, last = 0.0, [], [], None
    try:
        for action in LESSON.actions:
            for k in range(3):
                gesture = LESSON.gesture_of(action)
                x = record_demonstration(sim, gesture, draw_variation(gesture, demo_rng(0, action, k), LESSON.variation))
                t, rested = _feed(rule, t, np.repeat((x[0] if last is None else last)[None], 100, axis=0), rng)
                first = t + DT
                t, moved = _feed(rule, t, x, rng)
                found += rested + moved
                truth.append((first, t))
                last = x[-1]
        t, rested = _feed(rule, t, np.repeat(last[None], 100, axis=0), rng)
        found += rested
    finally:
        sim.close()
    assert [b.phase for b in found] == ["begin", "end"] * len(truth)
    for (first, final), begin, end in zip(truth, found[::2], found[1::2], strict=True):
        assert begin.stamp == pytest.approx(first, abs=0.07)
        assert -0.45 <= end.stamp - final <= 0.01


def test_a_bump_is_no_demonstration_and_a_begin_is_told_only_once_the_motion_lasts() -> None:
    rule = StillnessRule(StillnessParams(min_duration_s=0.4))
    still = np.zeros(4)
    t, found = 0.0, []
    for _ in range(20):
        t += DT
        found += rule.feed(t, still)
    for k in range(5):  # 0.1 s at 2 rad/s, then still
        t += DT
        found += rule.feed(t, still + 0.04 * (k + 1))
    for _ in range(60):
        t += DT
        found += rule.feed(t, still + 0.2)
    assert found == [] and not rule.moving
    begun_at = t + DT
    for k in range(30):  # 0.6 s of motion: told 0.4 s in, stamped at its first sample
        t += DT
        told = rule.feed(t, still + 0.2 + 0.04 * (k + 1))
        assert told == ([Boundary("begin", begun_at)] if k == 20 else [])


def test_a_motion_is_cut_at_max_duration_and_what_follows_is_a_new_one() -> None:
    rule = StillnessRule(StillnessParams(max_duration_s=1.0))
    found = [b for k in range(150) for b in rule.feed(k * DT, [np.sin(k * DT * 4.0), 0.0, 0.0, 0.0])]
    assert [b.phase for b in found] == ["begin", "end", "begin", "end", "begin"]
    assert found[1].stamp - found[0].stamp == pytest.approx(1.0, abs=DT)


def test_stillness_refuses_nan_ignores_stale_samples_and_bad_thresholds() -> None:
    rule = StillnessRule()
    with pytest.raises(ValueError, match="non-finite"):
        rule.feed(0.0, [0.0, np.nan, 0.0, 0.0])
    assert rule.feed(1.0, [0.0] * 4) == [] and rule.feed(1.0, [5.0] * 4) == [] and rule.feed(0.5, [5.0] * 4) == []
    assert not rule.moving  # the stale jump moved nothing
    with pytest.raises(ValueError, match="still_speed"):
        StillnessParams(move_speed=0.1, still_speed=0.2)


def test_the_button_rule_is_the_time_its_button_is_held_and_ignores_the_caress() -> None:
    rule = ButtonRule("rear")
    assert rule.feed(1.0, "middle", True) == [] and rule.feed(1.2, "middle", False) == []  # the caress's pad
    assert rule.feed(2.0, "rear", True) == [Boundary("begin", 2.0)]
    assert rule.feed(2.1, "rear", True) == []  # a repeated edge
    assert rule.feed(4.0, "rear", False) == [Boundary("end", 4.0)]


def test_a_session_marks_episodes_and_its_demonstrations_with_their_learn_flag() -> None:
    hand = HandLesson()
    assert hand.boundary(Boundary("begin", 0.5)) is None  # before any session: the robot's own motion
    marks = hand.session(TeachingSession(episode="fold1", phase="learn"))
    assert [(m.episode, m.phase) for m in marks] == [("fold1", "begin")] and hand.by_hand
    assert hand.session(TeachingSession(episode="fold1", phase="learn")) == []  # replayed: nothing again
    begin = hand.boundary(Boundary("begin", 1.0))
    assert begin is not None and begin.learn and begin.demo_id == episode_demo_id("fold1", 1)
    assert hand.session(TeachingSession(episode="fold1", phase="test")) == []
    end = hand.boundary(Boundary("end", 3.0))  # begun while learning: learned
    assert end is not None and (end.demo_id, end.phase, end.stamp, end.learn) == (begin.demo_id, "end", 3.0, True)
    asked = hand.boundary(Boundary("begin", 4.0))
    assert asked is not None and not asked.learn and asked.demo_id == episode_demo_id("fold1", 2)
    hand.boundary(Boundary("end", 5.0))
    done = hand.session(TeachingSession(episode="fold1", phase="done"))
    assert [(m.phase, m.demos) for m in done] == [("end", 2)] and not hand.by_hand
    assert hand.boundary(Boundary("begin", 6.0)) is None  # regenerating: no demonstration
    again = hand.session(TeachingSession(episode="fold2", phase="learn"))
    assert [(m.episode, m.phase) for m in again] == [("fold2", "begin")]
    switched = hand.session(TeachingSession(episode="fold3", phase="learn"))  # fold2 never said done
    assert [(m.episode, m.phase, m.demos) for m in switched] == [("fold2", "end", 0), ("fold3", "begin", 0)]


def test_demonstration_ids_are_opaque_distinct_and_the_same_on_both_sides() -> None:
    ids = [episode_demo_id("fold1", n) for n in range(1, 60)]
    assert len(set(ids)) == len(ids) and not any(c.isdigit() for i in ids for c in i)
    assert episode_demo_id("fold2", 1) != ids[0] and episode_demo_id("fold1", 1) == ids[0]
    with pytest.raises(ValueError):
        episode_demo_id("fold1", 0)


def test_what_the_robot_says() -> None:
    def score(predicted: str | None, effect: str | None, learned: bool) -> RecognitionScore:
        return RecognitionScore(demo_id="d", predicted=predicted, effect=effect, score=0, log_likelihood=None,
                                learned=learned)

    concept = {"happy": "happiness", "angry": "anger"}.__getitem__
    assert utterance(score(None, "happy", True), True, concept) == "I learned it: that means happiness."
    assert utterance(score("angry", None, False), True, concept) == "I saw no reaction, so I did not learn that one."
    assert utterance(score("angry", "happy", False), False, concept) == "I think that means anger."
    assert utterance(score(None, None, False), False, concept) == "I do not know that one yet."
