"""What an agent's setup imports (``Agent.imports``: its core, its robot, vision or learning
libraries) is imported on a worker thread before the agent is made: a loop other agents serve on
never waits for it, and a config check, which imports only the class, loads none of it."""

from __future__ import annotations

import sys
import threading

import pytest

from cil.runtime.agent import Agent
from tests.support.agents import EchoAgent

pytestmark = [pytest.mark.integration]

PROBE = "tests.support.import_probe"


class SlowImporter(Agent):
    """Its setup needs a module that takes 0.3 s to import."""

    imports = (PROBE,)

    async def setup(self) -> None:
        from tests.support import import_probe

        self.imported_on = import_probe.IMPORTED_ON


async def test_an_agents_imports_load_off_the_loop_and_hold_no_loop_mate(cil_agents):
    sys.modules.pop(PROBE, None)
    echo = await cil_agents.start(EchoAgent, "echo")
    slow = await cil_agents.start(SlowImporter, "slow")  # on the loop echo serves on
    assert slow.imported_on != threading.current_thread().name
    assert echo.lag.figures().max_ms < 250, echo.lag.figures()  # the 0.3 s import did not hold echo's loop


async def test_what_an_agents_info_announces_is_built_before_it_is_up(cil_agents):
    """Its declarations' JSON Schemas (25 kB for the memory) are built off the loop at start: built
    by the first info query, they held a robot's loop (five agents) 0.1-0.3 s in the fleet test."""
    echo = await cil_agents.start(EchoAgent, "echo")
    assert "declarations" in vars(echo.bus.interface)  # cached: an info query builds nothing
    assert echo.info().declares is echo.bus.interface.declarations
