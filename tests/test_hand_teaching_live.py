"""Teaching by hand, live: the scripted person teaches the stand-in NAO a small fold over ROS 2
topics, and no teacher agent marks anything. The hand-teaching agent finds each demonstration by
the arm's stillness, perception cuts it and reads the person's reaction from the camera or the
head, the memory learns the training set and recognises the held-out one, and the robot says
what it learned. Real Zenoh on loopback, multicast scouting off, the stand-in behind zenoh-ros2-sdk."""

from __future__ import annotations

import pytest

from cil.agents.hand_teaching.agent import HandTeachingAgent
from cil.agents.memory.agent import MemoryAgent
from cil.agents.perception.agent import PerceptionAgent
from cil.agents.ros2_body.agent import Ros2BodyAgent
from cil.agents.ros2_standin.agent import StandInAgent
from cil.behaviours.lesson import load_lesson
from cil.messages import Keys
from cil.sim.ros2_person import fold_demonstrations
from cil.testing import Agents

pytestmark = [pytest.mark.integration, pytest.mark.slow]

LESSON = load_lesson()
ACTIONS = ["fist_up_down", "heart_sign", "strike_right"]  # happiness (a face), love (a caress), anger (a face)
PERSON = {"per_action": 2, "actions": ACTIONS, "folds": 2, "fold": 0, "seed": 1, "face_s": 0.8, "pause_s": 0.4,
          "start_after_s": 0.5, "wait_for_agents": ["body", "hand", "perception", "memory"]}


async def test_a_fold_taught_by_hand_is_found_perceived_learned_recognised_and_told(agents: Agents,
                                                                                    sdk_port: int) -> None:
    marks = agents.client.subscribe(Keys.DEMO_MARKS)
    episodes = agents.client.subscribe(Keys.EPISODES)
    demonstrations = agents.client.subscribe(Keys.DEMONSTRATIONS)
    scores = agents.client.subscribe(Keys.SCORES)
    said = agents.client.subscribe(Keys.SAY)
    labels = agents.client.subscribe(Keys.EVAL_LABELS)
    await agents.start(Ros2BodyAgent, "body")
    await agents.start(HandTeachingAgent, "hand")
    await agents.start(PerceptionAgent, "perception", {"per_expression": 40})
    # One demonstration per action: with the default floor relative to the variance seen so far, the
    # first exemplars are floored by one or two gestures' own variance and one of the three held-out
    # demonstrations goes to another concept (docs/memory.md, "Scale-free defaults"); this test is
    # about the lesson taught by hand, so its memory keeps the floor in radians.
    await agents.start(MemoryAgent, "memory", {"regenerate": False,
                                               "memory": {"covar_floor": "input_units", "min_covar": 0.03}})
    await agents.start(StandInAgent, "robot", {"speedup": 2.0, "camera_rate_hz": 10.0, "person": PERSON})
    expected = fold_demonstrations(LESSON, 2, 2, 0, 1, ACTIONS)
    end = await episodes.until(lambda m: m.phase == "end", timeout=120.0, what="the episode's end (done)")
    assert [(m.demo_id, m.phase, m.learn) for m in marks.messages] == [
        (d.demo_id, phase, d.split == "train") for d in expected for phase in ("begin", "end")]
    assert [(m.episode, m.phase) for m in episodes.messages] == [("fold1", "begin"), ("fold1", "end")]
    assert end.demos == len(expected)
    for _ in expected:
        await scores.next(timeout=30.0)
    for _ in expected:
        await said.next(timeout=10.0)
    assert [(m.demo_id, m.split) for m in labels.messages] == [(d.demo_id, d.split) for d in expected]
    truth = {d.demo_id: LESSON.effect_of(d.action) for d in expected}
    assert {e.demo_id: e.effect for e in demonstrations.messages} == truth  # every reaction read, face or caress
    assert all(len(e.sequence.to_numpy()) > 50 for e in demonstrations.messages)  # whole gestures, > 1 s
    held_out = {s.demo_id: s.predicted for s in scores.messages if not s.learned}
    assert held_out == {d.demo_id: truth[d.demo_id] for d in expected if d.split == "test"}
    words = [s.text for s in said.messages]
    assert words[:3] == [f"I learned it: that means {LESSON.concept_of(d.action)}." for d in expected[:3]]
    assert words[3:] == [f"I think that means {LESSON.concept_of(d.action)}." for d in expected[3:]]
