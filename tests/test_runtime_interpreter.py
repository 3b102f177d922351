"""The interpreter policy of a process that serves agents (runtime.interpreter)."""

from __future__ import annotations

import gc
import pickle
import sys

import pytest

from cil.runtime.agent import Agent
from cil.runtime.config import LaunchSettings
from cil.runtime.interpreter import InterpreterPolicy
from cil.runtime.schemas import Empty, Message, Service


def test_the_policy_comes_from_the_launch_table_and_crosses_spawn():
    policy = InterpreterPolicy.of(LaunchSettings(gil_switch_ms=2.5, freeze_heap=False))
    assert policy == InterpreterPolicy(gil_switch_ms=2.5, freeze_heap=False)
    assert pickle.loads(pickle.dumps(policy)) == policy  # what a launcher hands a spawned process


def test_the_switch_interval_holds_inside_and_is_restored():
    before = sys.getswitchinterval()
    with InterpreterPolicy(gil_switch_ms=1.0, freeze_heap=True).applied():
        assert sys.getswitchinterval() == 0.001
    assert sys.getswitchinterval() == before


def test_the_heap_is_frozen_once_an_agent_is_up_and_collected_after():
    assert gc.get_freeze_count() == 0
    with InterpreterPolicy(gil_switch_ms=1.0, freeze_heap=True).applied() as ready:
        assert gc.get_freeze_count() == 0  # start-up: nothing frozen yet
        ready(object())  # an agent is up
        frozen = gc.get_freeze_count()
        assert frozen > 10_000  # the test process's modules and objects: out of full collections
        ready(object())  # a second agent of the process
        assert gc.get_freeze_count() >= frozen
    assert gc.get_freeze_count() == 0  # back to the collector, garbage among them included


def test_a_policy_without_the_freeze_freezes_nothing():
    with InterpreterPolicy(gil_switch_ms=1.0, freeze_heap=False).applied() as ready:
        ready(object())
        assert gc.get_freeze_count() == 0


class Settings(Message):
    switch_ms: float
    frozen: int


SETTINGS = Service("test/interpreter/{agent}", Empty, Settings, "the interpreter settings of the agent's process")


class Probe(Agent):
    """Says what its process's interpreter holds."""

    serves = (SETTINGS,)

    async def setup(self) -> None:
        self.bus.serve(SETTINGS, self.settings, agent=self.name)

    async def settings(self, _: Empty) -> Settings:
        return Settings(switch_ms=sys.getswitchinterval() * 1000, frozen=gc.get_freeze_count())


@pytest.mark.integration
async def test_a_spawned_agent_process_holds_the_launch_policy(cil_agents, cil_client):
    """What `cil launch` spawns applies the config's policy itself: its switch interval, and its
    start-up heap frozen once its agent is up."""
    await cil_agents.spawn(Probe, "probe")
    settings = await cil_client.call(SETTINGS, Empty(), agent="probe")
    assert settings.switch_ms == pytest.approx(LaunchSettings().gil_switch_ms)
    assert settings.frozen > 10_000
