"""How `cil launch` (and `cil.testing`'s ``spawn``) start agent processes: forked from a fork server
that imported the runtime once (runtime.launcher.process_context), each with its launcher's
environment as it is when the agent starts, not as it was when the server started."""

from __future__ import annotations

import multiprocessing
import os

import pytest

from cil.runtime.agent import Agent
from cil.runtime.launcher import FORK_SERVER_PRELOAD, process_context
from cil.runtime.orphan import pidfds_work
from cil.runtime.schemas import Empty, Message, Service

pytestmark = pytest.mark.integration


class Process(Message):
    mark: str | None  #: the test's environment variable as the agent's process sees it
    start_method: str  #: how multiprocessing started the agent's process


PROCESS = Service("test/process/{agent}", Empty, Process, "what the agent's process holds")


class ProcessProbe(Agent):
    serves = (PROCESS,)

    async def setup(self) -> None:
        self.bus.serve(PROCESS, self.answer, agent=self.name)

    async def answer(self, _: Empty) -> Process:
        return Process(mark=os.environ.get("CIL_TEST_MARK"), start_method=multiprocessing.get_start_method())


def test_agents_are_forked_from_a_server_where_pidfds_tell_them_their_launcher_has_gone():
    assert pidfds_work()  # Linux, where CI runs: the fast path is the one tested
    assert process_context().get_start_method() == "forkserver"
    assert "cil.runtime.launcher" in FORK_SERVER_PRELOAD  # the runtime, Zenoh and pydantic: every agent needs them


async def test_each_agent_gets_the_environment_of_its_start(cil_agents, cil_client, monkeypatch):
    monkeypatch.setenv("CIL_TEST_MARK", "first")
    await cil_agents.spawn(ProcessProbe, "first")  # the fork server starts here, if no test started it
    monkeypatch.setenv("CIL_TEST_MARK", "second")
    await cil_agents.spawn(ProcessProbe, "second")
    monkeypatch.delenv("CIL_TEST_MARK")
    await cil_agents.spawn(ProcessProbe, "third")
    first, second, third = [await cil_client.call(PROCESS, Empty(), agent=name) for name in ("first", "second", "third")]
    assert (first.mark, second.mark, third.mark) == ("first", "second", None)
    assert {first.start_method, second.start_method, third.start_method} == {"forkserver"}
