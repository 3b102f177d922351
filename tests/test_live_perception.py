"""Teacher, body, third agent and perception over Zenoh: each demonstration event carries the
effect Table I expects, and no action label reaches the learning side."""

from __future__ import annotations

import asyncio
import itertools
import math

import pytest

from cil.agents.body.agent import BodyAgent
from cil.agents.perception.agent import PerceptionAgent
from cil.agents.responder.agent import ResponderAgent
from cil.agents.teacher.agent import TeacherAgent
from cil.behaviours.lesson import default_lesson
from cil.runtime.agent import Agent
from cil.messages import DemoMark, DemonstrationEvent, EvalLabel, JointState, Keys, Reaction
from cil.runtime.schemas import RuntimeKeys
from tests.conftest import eventually

pytestmark = [pytest.mark.integration, pytest.mark.slow]


class Learner(Agent):
    """Stands where the memory stands: reads demonstration events (and, to check, the labels)."""

    subscribes = (Keys.DEMONSTRATIONS, Keys.EVAL_LABELS, Keys.REACTIONS)

    async def setup(self) -> None:
        self.events: list[DemonstrationEvent] = []
        self.labels: dict[str, str] = {}
        self.reactions: list[Reaction] = []
        self.bus.subscribe(Keys.DEMONSTRATIONS, self._event)
        self.bus.subscribe(Keys.EVAL_LABELS, self._label)
        self.bus.subscribe(Keys.REACTIONS, self._reaction)

    async def _event(self, msg: DemonstrationEvent) -> None:
        self.events.append(msg)

    async def _label(self, msg: EvalLabel) -> None:
        self.labels[msg.demo_id] = msg.action

    async def _reaction(self, msg: Reaction) -> None:
        self.reactions.append(msg)


async def test_demonstration_events_carry_the_expected_effect(agents):
    table = default_lesson()
    learner = await agents.start(Learner, "learner")
    await agents.start(BodyAgent, "body")
    await agents.start(ResponderAgent, "responder")
    await agents.start(PerceptionAgent, "perception", PerceptionAgent.Params(per_expression=80))
    n = len(agents.tasks)
    await agents.start(TeacherAgent, "teacher", TeacherAgent.Params(
        per_action=1, seed=11, protocol="train_all", wait_for="demonstration", announce_episodes=False,
        wait_for_agents=["body", "responder", "perception", "learner"]))
    await asyncio.wait_for(agents.tasks[n], 180)
    await eventually(lambda: len(learner.events) == 9, what="9 demonstration events")

    correct = [e.effect == table.effect_of(learner.labels[e.demo_id]) for e in learner.events]
    assert sum(correct) >= 9, [(learner.labels[e.demo_id], e.effect) for e in learner.events]
    assert all(e.source == "teacher" and e.learn and len(e.sequence.shape) == 2 for e in learner.events)
    # the payload the learning side reads names no action
    actions = set(table.actions)
    assert not any(a in e.model_dump_json() for e in learner.events for a in actions)
    assert len(learner.reactions) == 9


async def test_a_demonstration_performed_again_or_ended_twice_is_published_once(cil_agents, cil_client):
    """The teacher performs a lesson again before perception published it (a retry), and its end
    mark comes twice (a recording replayed into a live system): one event, of the last attempt."""
    await cil_agents.start(PerceptionAgent, "perception", PerceptionAgent.Params(per_expression=80, window_s=0.5))
    events = cil_client.subscribe(Keys.DEMONSTRATIONS)
    errors = cil_client.subscribe(RuntimeKeys.ERRORS)
    for topic in (Keys.DEMO_MARKS, Keys.JOINT_STATES):
        await cil_client.subscribed(topic)
    seq = itertools.count()

    def frames(start: float, end: float) -> None:
        for k in range(round(start * 50), round(end * 50)):
            t = k / 50
            cil_client.publish(Keys.JOINT_STATES, JointState(stamp=t, seq=next(seq), names=("a", "b"),
                                                             positions=(math.sin(t), math.cos(t))))

    def mark(phase: str, stamp: float) -> None:
        cil_client.publish(Keys.DEMO_MARKS, DemoMark(demo_id="d1", phase=phase, stamp=stamp))

    mark("begin", 0.0)
    frames(0.0, 1.2)
    mark("end", 1.0)
    frames(1.2, 1.4)
    mark("begin", 2.0)  # again, before the first attempt's window has passed
    frames(1.4, 3.1)
    mark("end", 3.0)
    mark("end", 3.0)
    frames(3.1, 3.3)
    event = await events.next(timeout=20)
    assert event.demo_id == "d1" and event.stamp_begin >= 2.0, event
    await asyncio.sleep(2.0)  # every window has passed
    assert len(events.messages) == 1 and errors.messages == [], (events.messages[1:], errors.messages)
