"""The third agent's human timing, live: reactions come after a drawn delay, stamped with the
time they were captured on the body's clock; perception takes the on-time ones, drops the late
ones (never shifting them onto the next demonstration) and publishes missing ones as unknown."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from cil.agents.body.agent import BodyAgent
from cil.agents.perception.agent import PerceptionAgent
from cil.agents.responder.agent import ResponderAgent
from cil.agents.responder.reactions import ReactionErrors, Reactor
from cil.agents.teacher.agent import TeacherAgent
from cil.behaviours.lesson import default_lesson
from cil.runtime.agent import Agent
from cil.messages import CameraFrame, DemoMark, DemonstrationEvent, EvalLabel, Keys, TactileEvent
from tests.conftest import eventually

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ACTIONS = ["strike_right", "hit_head", "heart_sign"]  # two faces and a caress
DELAY_S, DELAY_SEED = (0.3, 4.0), 126  # draws 0.32 3.78 0.54 3.92 0.76 0.68 s
ERRORS = ReactionErrors(error_rate=0.3, missing_share=1.0, seed=1)  # the third reaction is missing
WINDOW_S = 2.0  # on time: <= 0.9 s; late: >= 3.0 s


class Watcher(Agent):
    subscribes = (Keys.DEMONSTRATIONS, Keys.EVAL_LABELS, Keys.DEMO_MARKS, Keys.SCENE_VIEW, Keys.TACTILE)

    async def setup(self) -> None:
        self.events: list[DemonstrationEvent] = []
        self.labels: dict[str, str] = {}
        self.ends: dict[str, float] = {}
        self.seen: list[float] = []  # stamps of faces shown and touches felt
        self.bus.subscribe(Keys.DEMONSTRATIONS, self._event)
        self.bus.subscribe(Keys.EVAL_LABELS, self._label)
        self.bus.subscribe(Keys.DEMO_MARKS, self._mark)
        self.bus.subscribe(Keys.SCENE_VIEW, self._view)
        self.bus.subscribe(Keys.TACTILE, self._touch)

    async def _event(self, msg: DemonstrationEvent) -> None:
        self.events.append(msg)

    async def _label(self, msg: EvalLabel) -> None:
        self.labels[msg.demo_id] = msg.action

    async def _mark(self, msg: DemoMark) -> None:
        if msg.phase == "end":
            self.ends[msg.demo_id] = msg.stamp

    async def _view(self, msg: CameraFrame) -> None:
        self.seen.append(msg.stamp)

    async def _touch(self, msg: TactileEvent) -> None:
        if msg.pressed:
            self.seen.append(msg.stamp)


async def test_late_and_missing_reactions_are_unknown_and_on_time_ones_right(agents):
    table = default_lesson()
    delays = np.random.default_rng(DELAY_SEED).uniform(*DELAY_S, 6)
    reactor = Reactor(table, ERRORS)
    missing = [reactor.react("hit_head") is None for _ in delays]  # which draws miss does not depend on the action
    assert ((delays <= 0.9) | (delays >= 3.0)).all() and missing == [False, False, True, False, False, False]
    on_time = [d <= 0.9 and not m for d, m in zip(delays, missing)]

    watcher = await agents.start(Watcher, "watcher")
    await agents.start(BodyAgent, "body")
    await agents.start(ResponderAgent, "responder", ResponderAgent.Params(
        delay_s=DELAY_S, delay_seed=DELAY_SEED, error_rate=ERRORS.error_rate, missing_share=ERRORS.missing_share,
        error_seed=ERRORS.seed))
    await agents.start(PerceptionAgent, "perception", PerceptionAgent.Params(per_expression=80, window_s=WINDOW_S))
    n = len(agents.tasks)
    await agents.start(TeacherAgent, "teacher", TeacherAgent.Params(
        per_action=2, seed=5, actions=ACTIONS, protocol="train_all", wait_for="demonstration", announce_episodes=False,
        pause_s=max(DELAY_S) + 0.2,  # a late reaction comes before the next demonstration: it can only be dropped
        wait_for_agents=["body", "responder", "perception", "watcher"]))
    await asyncio.wait_for(agents.tasks[n], 180)
    await eventually(lambda: len(watcher.events) == 6, what="6 demonstration events")

    effects = [e.effect for e in watcher.events]
    expected = [table.effect_of(watcher.labels[e.demo_id]) if ok else None for e, ok in zip(watcher.events, on_time)]
    assert effects == expected, (effects, delays.round(2), missing)
    # every reaction was stamped when it was shown, its delay after the end it answers
    ends = [watcher.ends[e.demo_id] for e in watcher.events]
    for stamp in watcher.seen:
        k = max(i for i, end in enumerate(ends) if end <= stamp)
        assert stamp - ends[k] >= delays[k] - 0.05, (k, stamp - ends[k], delays[k])
    assert len(watcher.seen) >= 5 * 4  # four views of each face (the caress pressed once or more)
