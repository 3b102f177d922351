"""Reactions are attributed to demonstrations by time, whatever order the messages arrive in."""

import pytest

from cil.agents.perception.effects import Attribution, EffectMatcher


def test_reaction_after_the_end_answers_that_demonstration():
    m = EffectMatcher(window_s=5.0)
    m.begin("a", 0.0)
    assert m.end("a", 2.0) == []
    assert m.observe(2.0, "angry", 0.9) == [Attribution("a", "angry", 0.9)]


def test_reaction_arriving_before_the_end_mark_waits_for_it():
    m = EffectMatcher(window_s=5.0)
    m.begin("a", 0.0)
    assert m.observe(2.0, "happy", 0.8) == []
    assert m.end("a", 2.0) == [Attribution("a", "happy", 0.8)]


def test_a_touch_that_waits_for_the_end_keeps_its_weight():
    """A caress decides alone (it counts for all the votes); it must still when it came before the
    end mark (a robot that finds its demonstrations' ends by stillness tells them late)."""
    m = EffectMatcher(window_s=5.0)
    m.begin("a", 0.0)
    assert m.observe(2.1, "love", 1.0, weight=2) == []
    assert m.end("a", 2.0) == [Attribution("a", "love", 1.0, weight=2)]


def test_late_reaction_is_dropped_not_shifted_to_the_next_demonstration():
    m = EffectMatcher(window_s=5.0)
    m.begin("a", 0.0)
    m.end("a", 2.0)
    m.close("a")  # its window ran out: published without effect
    m.begin("b", 3.0)
    assert m.observe(2.0, "angry", 0.9) == []  # a's reaction, too late
    assert m.end("b", 5.0) == []
    assert m.observe(5.0, "love", 1.0) == [Attribution("b", "love", 1.0)]


def test_reaction_during_a_demonstration_is_not_its_effect_and_none_after_close():
    m = EffectMatcher(window_s=5.0)
    m.begin("a", 0.0)
    assert m.observe(1.0, "angry", 0.9) == []
    assert m.end("a", 2.0) == []
    assert m.observe(2.5, "unhappy", 0.7) == [Attribution("a", "unhappy", 0.7)]
    assert m.observe(2.6, "unhappy", 0.8) == [Attribution("a", "unhappy", 0.8)]
    m.close("a")
    assert m.observe(2.7, "happy", 0.7) == []


def test_a_late_reaction_during_the_next_demonstration_answers_the_one_that_ended_before_it():
    m = EffectMatcher(window_s=5.0)
    m.begin("a", 0.0)
    m.end("a", 2.0)
    m.begin("b", 2.5)  # the teacher went on before the third agent reacted to a
    assert m.observe(3.5, "angry", 0.9) == []  # b's end might still precede it
    assert m.end("b", 4.0) == [Attribution("a", "angry", 0.9)]
    assert m.observe(4.5, "happy", 0.9) == [Attribution("b", "happy", 0.9)]


def test_a_reaction_further_than_the_window_from_every_end_is_dropped():
    m = EffectMatcher(window_s=1.5)
    m.begin("a", 0.0)
    m.end("a", 2.0)
    assert m.observe(3.6, "angry", 0.9) == []
    assert m.observe(3.5, "angry", 0.9) == [Attribution("a", "angry", 0.9)]


def test_window_must_be_positive():
    with pytest.raises(ValueError, match="window_s must be > 0"):
        EffectMatcher(window_s=0.0)
