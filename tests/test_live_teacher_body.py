"""Teacher and body over Zenoh: complete, correctly delimited demonstrations cross the bus."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from cil.agents.body.agent import BodyAgent
from cil.agents.teacher.agent import TeacherAgent
from cil.agents.teacher.schedule import build_schedule, dataset_labels
from cil.behaviours.lesson import default_lesson
from cil.behaviours.gestures import draw_variation
from cil.runtime.agent import Agent
from cil.messages import CameraRequest, DemoMark, EvalLabel, JointState, JointTrajectoryCommand, Keys, TouchRequest
from cil.runtime.schemas import Delivery
from cil.runtime.wire import NDArray
from cil.sim.nao import NaoSim
from cil.sim.nao_model import PERCEIVED_JOINTS
from cil.sim.recording import demo_rng, record_demonstration
from tests.conftest import eventually

TABLE_I = default_lesson()
G = TABLE_I.gesture_of  # an action's gesture in Table I

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ACTIONS = ["strike_right", "hit_chest", "heart_sign"]


class Watcher(Agent):
    """Everything a learning-side listener could see, plus the evaluation key."""

    subscribes = (Keys.JOINT_STATES, Keys.DEMO_MARKS, Keys.EVAL_LABELS)

    async def setup(self) -> None:
        self.states: list[JointState] = []
        self.marks: list[DemoMark] = []
        self.labels: list[EvalLabel] = []
        self.bus.subscribe(Keys.JOINT_STATES, self._state, delivery=Delivery.LOSSLESS, depth=100_000)
        self.bus.subscribe(Keys.DEMO_MARKS, self._mark)
        self.bus.subscribe(Keys.EVAL_LABELS, self._label)

    async def _state(self, msg: JointState) -> None:
        self.states.append(msg)

    async def _mark(self, msg: DemoMark) -> None:
        self.marks.append(msg)

    async def _label(self, msg: EvalLabel) -> None:
        self.labels.append(msg)

    def demonstration(self, demo_id: str) -> np.ndarray:
        begin = next(m.stamp for m in self.marks if m.demo_id == demo_id and m.phase == "begin")
        end = next(m.stamp for m in self.marks if m.demo_id == demo_id and m.phase == "end")
        return np.array([s.positions for s in self.states if begin <= s.stamp <= end])


async def test_teacher_guides_body_and_demonstrations_are_exact(agents):
    watcher = await agents.start(Watcher, "watcher")
    await agents.start(BodyAgent, "body")
    params = TeacherAgent.Params(per_action=2, seed=3, actions=ACTIONS, protocol="train_all",
                                 wait_for="motion-end", wait_for_agents=["body", "watcher"], announce_episodes=False)
    teacher_task_count = len(agents.tasks)
    await agents.start(TeacherAgent, "teacher", params)
    teacher = agents.tasks[teacher_task_count]
    await asyncio.wait_for(teacher, 120)  # the teacher finishes its schedule
    await eventually(lambda: sum(m.phase == "end" for m in watcher.marks) == 6, what="6 end marks")

    lessons = build_schedule(dataset_labels(tuple(ACTIONS), 2), protocol="train_all", folds=2, fold=None, seed=3)[0]
    assert [m.demo_id for m in watcher.marks if m.phase == "begin"] == [l.demo_id for l in lessons.lessons]
    assert {(lab.demo_id, lab.action) for lab in watcher.labels} == {(l.demo_id, l.action) for l in lessons.lessons}
    seqs = [s.seq for s in watcher.states]
    assert seqs == list(range(len(seqs)))  # nothing lost, in order
    with NaoSim() as sim:  # the same demonstrations recorded offline, bit for bit
        for lesson in lessons.lessons:
            variation = draw_variation(G(lesson.action), demo_rng(3, lesson.action, lesson.repetition))
            expected = record_demonstration(sim, G(lesson.action), variation)
            live = watcher.demonstration(lesson.demo_id)
            assert live.shape == expected.shape
            assert np.array_equal(live, expected), lesson.demo_id


class Commander(Watcher):
    """A watcher that also commands the body, as the memory does to regenerate a motion."""

    publishes = (Keys.JOINT_TRAJECTORY,)

    async def knows_a_body(self, known: bool = True, timeout: float = 10.0) -> None:
        """Wait until this agent's session knows a subscriber of the trajectory key (or, ``known``
        False, knows none): a command published before a restarted body's subscriber is known here
        reaches nobody (a CI run's restarted body never got its command)."""
        probe = self.bus.session.declare_publisher(Keys.JOINT_TRAJECTORY.key(self.bus.namespace))
        try:
            await eventually(lambda: probe.matching_status.matching == known, timeout,
                             what=f"the trajectory key {'matched' if known else 'unmatched'}")
        finally:
            probe.undeclare()

    def perform(self, command_id: str, seconds: float) -> None:
        t = np.linspace(0, seconds, round(seconds * 50))[:, None]
        q = 0.3 * np.sin(t * np.array([1.0, 1.3, 0.7, 1.1])) + np.array([0.5, -0.2, 1.0, 0.6])
        self.bus.publish(Keys.JOINT_TRAJECTORY, JointTrajectoryCommand(
            command_id=command_id, rate_hz=50.0, names=PERCEIVED_JOINTS, positions=NDArray.from_numpy(q)))


async def test_a_body_stopped_mid_motion_resumes_its_clock_after_every_stamp_it_published(agents):
    """In lockstep the body's clock runs ahead of the wall clock: a body that died in a motion,
    before it could save the stamp that motion reached, resumed behind stamps it had published,
    and the third agent's reactions, stamped by the clock it had seen, fell outside perception's
    window (a training demonstration lost its effect when the body was killed mid-run)."""
    commander = await agents.start(Commander, "commander")
    await agents.start(BodyAgent, "body")
    first = agents.tasks[-1]
    await commander.knows_a_body()
    commander.perform("long", 60.0)  # 3000 samples: minutes of lockstep work, far from done below
    await eventually(lambda: len(commander.states) >= 300, timeout=30, what="300 joint states of the long motion")
    first.cancel()  # gone mid-motion: it never reaches the motion's end, where it saved its clock before
    await asyncio.gather(first, return_exceptions=True)
    await commander.knows_a_body(False)
    before = len(commander.states)
    published = max(s.stamp for s in commander.states)
    await agents.start(BodyAgent, "body")
    await commander.knows_a_body()
    commander.perform("after", 1.0)
    await eventually(lambda: len(commander.states) >= before + 50, timeout=30, what="the restarted body's motion")
    resumed = [s.stamp for s in commander.states[before:]]
    assert min(resumed) > published, (min(resumed), published)


async def test_a_caress_is_stamped_when_it_begins_not_when_its_simulation_is_done(cil_agents, cil_client):
    """Lockstep: the body computes a caress before it publishes it; its contact is stamped with the
    clock when the caress began (as a motion's first sample is), not after that computation, which
    takes longer the busier the machine (the third agent's reaction then fell later in perception's
    window: a caress stamped 1.45 s after the motion it answered, beside a restarting perception)."""
    await cil_agents.start(BodyAgent, "body")
    contacts = cil_client.subscribe(Keys.TACTILE)
    await cil_client.subscribed(Keys.TOUCH)
    before = (await cil_client.call(Keys.CAMERA_SNAPSHOT, CameraRequest(width=64, height=48))).stamp
    asked = time.monotonic()
    cil_client.publish(Keys.TOUCH, TouchRequest(duration_s=10))  # 500 samples to compute
    pressed = await contacts.until(lambda event: event.pressed, timeout=60)
    took = time.monotonic() - asked  # the request's way there, the caress's computation, the event's way back
    assert took > 0.05, "the caress computed too fast to tell the stamps apart"
    assert pressed.stamp - before < took / 2, (pressed.stamp - before, took)
