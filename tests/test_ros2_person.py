"""The scripted person (sim/ros2_person.py) teaching the stand-in NAO while the ROS 2 body watches:
what the body publishes comes only from the robot's topics, a hand moving the arm, a face before
the camera, a caress on the head, and what the person did is the ground truth. Real Zenoh on
loopback, multicast scouting off, the stand-in behind zenoh-ros2-sdk."""

from __future__ import annotations

import asyncio
import threading

import cv2
import numpy as np
import pytest

from cil.agents.ros2_body.agent import Ros2BodyAgent
from cil.agents.ros2_standin.agent import StandInAgent
from cil.behaviours.lesson import load_lesson
from cil.behaviours.protocol import fold_plan
from cil.messages import Keys
from cil.sim.faces import render_view
from cil.sim.ros2_person import Demonstration, ScriptedPerson, Shown, fold_demonstrations
from cil.sim.ros2_standin import StandInNao
from cil.testing import Agents

pytestmark = [pytest.mark.integration, pytest.mark.slow]

LESSON = load_lesson()
VIEW = (80, 60)  #: the body's view size in the live test


def test_a_folds_demonstrations_are_the_protocols_training_order_then_its_held_out_ones() -> None:
    demos = fold_demonstrations(LESSON, per_action=5, folds=5, fold=2, seed=7)
    labels = [(a, k) for a in LESSON.actions for k in range(5)]
    plan = fold_plan(tuple(a for a, _ in labels), 5, 7)[2]
    assert [(d.action, d.repetition) for d in demos] == [labels[i] for i in plan.train_order + plan.test]
    assert [d.split for d in demos] == ["train"] * len(plan.train_order) + ["test"] * len(LESSON.actions)
    assert sorted(d.action for d in demos if d.split == "test") == sorted(LESSON.actions)  # one of each held out
    assert len({d.demo_id for d in demos}) == len(demos) and not any(d.action in d.demo_id for d in demos)


async def test_the_person_teaches_the_stand_in_and_the_body_perceives_it_from_ros_topics(agents: Agents,
                                                                                         sdk_port: int) -> None:
    states = agents.client.subscribe(Keys.JOINT_STATES)
    views = agents.client.subscribe(Keys.SCENE_VIEW)
    tactile = agents.client.subscribe(Keys.TACTILE)
    await agents.start(Ros2BodyAgent, "body", {"view_rate_hz": 10.0, "view_width": VIEW[0], "view_height": VIEW[1]})
    robot = await asyncio.to_thread(StandInNao, sdk_port, rate_hz=50.0, speedup=2.0, camera_rate_hz=10.0)
    stop = threading.Event()
    served = asyncio.get_running_loop().run_in_executor(None, robot.run, stop)
    person = ScriptedPerson(robot, LESSON, seed=3, face_seed=4, face_s=1.0, pause_s=0.3)
    demos = [Demonstration("p-a", "fist_up_down", 0, "train"), Demonstration("p-b", "heart_sign", 1, "test")]
    try:
        await views.until(lambda v: True, timeout=20.0, what="a view from the stand-in's camera")
        shown = await asyncio.to_thread(lambda: list(person.play(demos)))
        pressed = await tactile.until(lambda e: e.pressed, timeout=10.0, what="the caress")
    finally:
        stop.set()
        await served
        await asyncio.to_thread(robot.close)
    assert shown == [Shown("p-a", "fist_up_down", "happy", "train"), Shown("p-b", "heart_sign", "love", "test")]
    assert pressed.sensor == "middle"
    moved = np.array([s.positions for s in states.messages])
    assert np.ptp(moved, axis=0).max() > 0.3  # the body's joint stream is the guided arm's
    face, _ = render_view(LESSON.face_shape("happy"), np.random.default_rng([4, 1]), size=robot.camera_size)
    expected = cv2.resize(face, VIEW, interpolation=cv2.INTER_AREA).astype(int)
    distance = [np.abs(v.image.to_bgr().astype(int) - expected).max() for v in views.messages]
    assert min(distance) <= 1  # the face the person showed reached the scene view as the camera saw it
    assert distance[0] > 50  # and the first view, before it, was the world, not the face


async def test_the_stand_in_agents_person_puts_each_demonstrations_ground_truth_on_the_evaluation_key(
        agents: Agents, sdk_port: int) -> None:
    """As launched: the stand-in agent's person teaches its fold; eval/labels carries what it did."""
    labels = agents.client.subscribe(Keys.EVAL_LABELS)
    tactile = agents.client.subscribe(Keys.TACTILE)
    states = agents.client.subscribe(Keys.JOINT_STATES)
    person = {"per_action": 2, "actions": ["fist_up_down", "heart_sign"], "folds": 2, "fold": 1, "seed": 5,
              "face_s": 0.5, "pause_s": 0.2, "start_after_s": 0.5}
    await agents.start(Ros2BodyAgent, "body")
    await agents.start(StandInAgent, "robot", {"speedup": 2.0, "camera_rate_hz": 5.0, "person": person})
    expected = fold_demonstrations(LESSON, 2, 2, 1, 5, ["fist_up_down", "heart_sign"])
    for _ in expected:
        await labels.next(timeout=30.0)
    pressed = await tactile.until(lambda e: e.pressed, timeout=5.0, what="the caress of heart_sign")
    assert [(m.demo_id, m.action, m.split) for m in labels.messages] == [(d.demo_id, d.action, d.split)
                                                                         for d in expected]
    assert [d.split for d in expected] == ["train", "train", "test", "test"]
    assert pressed.sensor == "middle"
    moved = np.array([s.positions for s in states.messages])
    assert np.ptp(moved, axis=0).max() > 0.3


def test_a_fold_outside_the_folds_or_an_unknown_action_is_refused() -> None:
    with pytest.raises(ValueError, match="fold 5 is not among the 5 folds"):
        StandInAgent.Params.model_validate({"person": {"fold": 5}})
    with pytest.raises(ValueError, match=r"actions \['juggle'\] are not in the lesson"):
        fold_demonstrations(LESSON, 1, 2, 0, 0, ["juggle"])
