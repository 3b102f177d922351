"""The scripted person (sim/ros2_person.py) reacting to the stand-in NAO's own motions: the robot
performs a gesture through the ROS 2 body (``body/cmd/joints`` -> ``/joint_angles`` -> the
stand-in's arm), the person names it with the third agent's recogniser and answers as the lesson
says, a face before the camera or a caress, which the body perceives from the robot's topics; a
motion of the person's own hand, or targets sent while it guides, get no reaction. Real Zenoh on
loopback, multicast scouting off, the stand-in behind zenoh-ros2-sdk."""

from __future__ import annotations

import asyncio
import threading

import cv2
import numpy as np
import pytest

from cil.agents.ros2_body.agent import Ros2BodyAgent
from cil.agents.ros2_standin.agent import StandInAgent
from cil.behaviours.gestures import draw_variation
from cil.behaviours.lesson import load_lesson
from cil.messages import JointTrajectoryCommand, Keys
from cil.runtime.wire import NDArray
from cil.sim.faces import render_view
from cil.sim.nao import NaoSim
from cil.sim.nao_model import PERCEIVED_JOINTS
from cil.sim.recording import demo_rng, record_demonstration
from cil.sim.ros2_person import Reacted, ScriptedPerson, still_since
from cil.sim.ros2_standin import StandInNao
from cil.testing import Agents, eventually

LESSON = load_lesson()
VIEW = (80, 60)  #: the body's view size
RATE_HZ = 50.0
#: the motions' seed: not the recogniser's template seed (2000) nor the person's teaching seed (0)
MOTION_SEED = 5


def test_the_arm_comes_to_rest_where_its_last_samples_stay_within_the_tolerance() -> None:
    moving = np.array([[0.0, 0.0], [0.2, 0.0], [0.4, 0.1], [0.5, 0.1], [0.505, 0.1], [0.5, 0.1]])
    assert still_since(moving, 0.01) == 3  # the arm reached 0.5 at sample 3
    assert still_since(np.zeros((4, 2)), 0.01) == 0  # never moved
    assert still_since(moving[:3], 0.01) == 2  # still moving: only the last sample is "at rest"
    with pytest.raises(ValueError, match=r"samples must have shape \(T>=1, joints\), got \(3,\)"):
        still_since(np.zeros(3), 0.01)


def test_watching_asks_for_a_positive_quiet_time_and_tolerance() -> None:
    person = ScriptedPerson(None, LESSON)  # type: ignore[arg-type]  # refused before any robot is needed
    with pytest.raises(ValueError, match=r"quiet_s \(0\) and still_rad \(0.01\) must be > 0"):
        person.watch(quiet_s=0)


def robot_motions(actions: tuple[str, ...]) -> dict[str, np.ndarray]:
    """One demonstration of each action as the robot would regenerate it: the perceived joints'
    angles (T, 4) at RATE_HZ, recorded through a simulator of the test's own."""
    with NaoSim() as sim:
        return {a: record_demonstration(sim, LESSON.gesture_of(a), draw_variation(
            LESSON.gesture_of(a), demo_rng(MOTION_SEED, a, 0), LESSON.variation), RATE_HZ, LESSON.variation)
            for a in actions}


@pytest.mark.integration
@pytest.mark.slow
async def test_the_person_reacts_to_each_of_the_robots_own_motions_and_not_while_it_guides(
        agents: Agents, sdk_port: int) -> None:
    views = agents.client.subscribe(Keys.SCENE_VIEW)
    tactile = agents.client.subscribe(Keys.TACTILE)
    # the arm never reaches a posture the hand holds elsewhere: the body waits 1 s for it, then goes on
    body = await agents.start(Ros2BodyAgent, "body", {"arrive_timeout_s": 1.0, "view_rate_hz": 10.0,
                                                      "view_width": VIEW[0], "view_height": VIEW[1]})
    robot = await asyncio.to_thread(StandInNao, sdk_port, rate_hz=RATE_HZ, speedup=1.0, camera_rate_hz=10.0)
    stop = threading.Event()
    loop = asyncio.get_running_loop()
    served = loop.run_in_executor(None, robot.run, stop)
    person = ScriptedPerson(robot, LESSON, face_seed=4, face_s=0.5, pause_s=0.2, rate_hz=RATE_HZ, stop=stop)
    motions = await asyncio.to_thread(robot_motions, LESSON.actions)
    reactions: asyncio.Queue[Reacted] = asyncio.Queue()

    def watch() -> None:
        for seen in person.watch():
            loop.call_soon_threadsafe(reactions.put_nowait, seen)

    watching = loop.run_in_executor(None, watch)
    seen: dict[str, Reacted] = {}
    try:
        await views.next(timeout=20.0)
        await eventually(lambda: body.angles._publisher.matching_status.matching, what="the stand-in's /joint_angles")
        await agents.client.subscribed(Keys.JOINT_TRAJECTORY)
        for action, rows in motions.items():
            presses = sum(e.pressed for e in tactile.messages)
            agents.client.publish(Keys.JOINT_TRAJECTORY, JointTrajectoryCommand(
                command_id=f"regen-{action}", rate_hz=RATE_HZ, names=PERCEIVED_JOINTS,
                positions=NDArray.from_numpy(rows)))
            seen[action] = reaction = await asyncio.wait_for(reactions.get(), timeout=30.0)
            if reaction.effect == "love":
                await eventually(lambda n=presses: sum(e.pressed for e in tactile.messages) > n, timeout=5.0,
                                 what=f"the caress for {action}")
            else:
                face, _ = render_view(LESSON.face_shape(reaction.effect), np.random.default_rng([4, person.views]),
                                      size=robot.camera_size)
                expected = cv2.resize(face, VIEW, interpolation=cv2.INTER_AREA).astype(int)
                await views.until(lambda v, e=expected: np.abs(v.image.to_bgr().astype(int) - e).max() <= 1,
                                  timeout=5.0, what=f"the {reaction.effect} face for {action}")

        guided_from = robot.targets_taken
        guiding = asyncio.ensure_future(asyncio.to_thread(person.demonstrate, "hit_chest", 0))
        await eventually(lambda: robot.guiding, what="the person's hand on the arm")
        agents.client.publish(Keys.JOINT_TRAJECTORY, JointTrajectoryCommand(
            command_id="while-guided", rate_hz=RATE_HZ, names=PERCEIVED_JOINTS,
            positions=NDArray.from_numpy(motions["strike_left"][:20])))
        await eventually(lambda: robot.targets_taken - guided_from == 1 + 20 + 1, timeout=4.0,
                         what="the way in, the 20 targets and the last again, sent while the hand guides")
        assert robot.guiding  # all of them came while it guided (so none was followed)
        await guiding
        await asyncio.sleep(2.0)  # longer than the person's quiet time: a motion would have ended
    finally:
        stop.set()
        await served
        await watching
        await asyncio.to_thread(robot.close)
    right = sum(r.action == a for a, r in seen.items())
    print(f"the person recognised {right} of {len(seen)} robot motions: "
          + ", ".join(f"{a} -> {r.action} ({r.confidence:.2f}, {r.frames} frames)" for a, r in seen.items()))
    assert len(seen) == len(LESSON.actions)
    assert right >= len(LESSON.actions) - 1
    assert all(r.effect == LESSON.entry_for_action(r.action).effect for r in seen.values())
    assert reactions.empty()  # neither the targets sent while it guided nor its hand's motion got a reaction


@pytest.mark.integration
@pytest.mark.slow
async def test_the_stand_in_agents_person_reacts_to_the_robots_motion_once_it_has_taught(agents: Agents,
                                                                                        sdk_port: int) -> None:
    """As launched: after its fold (its last session ``done``), the person answers a motion the
    robot performs, here heart_sign's, with a caress."""
    sessions = agents.client.subscribe(Keys.TEACHING_SESSION)
    tactile = agents.client.subscribe(Keys.TACTILE)
    person = {"per_action": 1, "actions": ["fist_up_down", "heart_sign"], "folds": 2, "fold": 0,
              "face_s": 0.5, "pause_s": 0.2, "start_after_s": 0.5}
    await agents.start(Ros2BodyAgent, "body")
    await agents.start(StandInAgent, "robot", {"camera_rate_hz": 5.0, "person": person})
    rows = (await asyncio.to_thread(robot_motions, ("heart_sign",)))["heart_sign"]
    await sessions.until(lambda s: s.phase == "done", timeout=60.0, what="the person's fold taught")
    caresses = sum(e.pressed for e in tactile.messages)
    agents.client.publish(Keys.JOINT_TRAJECTORY, JointTrajectoryCommand(
        command_id="regen-love", rate_hz=RATE_HZ, names=PERCEIVED_JOINTS, positions=NDArray.from_numpy(rows)))
    await eventually(lambda: sum(e.pressed for e in tactile.messages) > caresses, timeout=30.0,
                     what="the person's caress for the robot's heart_sign")
