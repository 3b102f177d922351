"""cil.testing, the pytest plugin users install: the docs' example runs from an empty folder in
pytest-asyncio's strict mode (on the loop and in a process), a suite that uses none of its
fixtures sees no change, and what the fixtures hand out works on real Zenoh."""

from __future__ import annotations

import asyncio
import re
import signal
from pathlib import Path

import pytest

from cil.testing import LagWatch, assert_responsive
from cil.runtime.schemas import LoopLag
from tests.support.agents import ECHO, PING, PONG, EchoAgent, Ping

pytestmark = [pytest.mark.integration]

REPO = Path(__file__).resolve().parents[1]


def docs_example() -> str:
    """The Python block of docs/testing.md's "Testing your own agent" section."""
    text = (REPO / "docs" / "testing.md").read_text(encoding="utf-8")
    section = text.split("## Testing your own agent", 1)[1].split("\n## ", 1)[0]
    (block,) = re.findall(r"```python\n(.*?)```", section, re.S)
    return block


@pytest.mark.slow
def test_the_docs_example_runs_in_strict_mode_from_an_empty_folder(pytester: pytest.Pytester):
    pytester.makepyfile(test_counter=docs_example())
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-o", "asyncio_mode=strict", timeout=240)
    result.assert_outcomes(passed=2)
    for line in ("*cil: event-loop lag of each test's agents (p99 ms)*",  # worst first: any order
                 "test_counter.py::test_a_counter_counts_every_tick?loop?: test/c1 *",
                 "test_counter.py::test_a_counter_counts_every_tick?process?: test/c1 *"):
        result.stdout.fnmatch_lines([line])


UNRELATED_SUITE = """
import sys
import pytest

def test_sync():
    assert True

@pytest.mark.asyncio
async def test_marked():
    assert True

async def test_unmarked():  # strict mode: pytest-asyncio leaves it alone
    assert True

def test_nothing_of_cil_was_imported():
    assert not [m for m in sys.modules if m.startswith(("zenoh", "cil.runtime", "cil.testing.network"))]
"""


def test_a_suite_that_uses_no_fixture_sees_no_change(pytester: pytest.Pytester):
    pytester.makepyfile(test_unrelated=UNRELATED_SUITE)
    with_kit = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-rA", "--setup-plan")
    without = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-rA", "--setup-plan", "-p", "no:cil")
    plan = lambda result: [line for line in result.stdout.lines if "SETUP" in line or "TEARDOWN" in line]  # noqa: E731
    assert plan(with_kit) == plan(without)  # no autouse fixture of its own
    ran = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    bare = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-p", "no:cil")
    assert ran.parseoutcomes() == bare.parseoutcomes()
    assert ran.parseoutcomes()["passed"] == 3  # the unmarked coroutine was not run: still strict mode
    assert "cil:" not in ran.stdout.str()


async def test_a_spawned_agent_answers_reports_its_lag_and_can_be_killed(cil_agents, cil_client):
    echo = await cil_agents.spawn(EchoAgent, "echo", EchoAgent.Params(offset=5))
    assert (await cil_client.call(ECHO, Ping(n=1), agent="echo")).n == 6
    pongs = cil_client.subscribe(PONG)
    await cil_client.subscribed(PING)
    cil_client.publish(PING, Ping(n=2))
    assert (await pongs.next()).n == 7
    async with LagWatch(cil_client, every_s=0.2) as watch:
        await asyncio.sleep(1.0)
    assert watch.figures["test/echo"].samples > 5  # 20 ticks a second since it was up
    assert_responsive(watch.figures, p99_ms=10_000)
    echo.kill()
    assert await echo.wait(10) == -signal.SIGKILL
    for _ in range(100):  # the router drops a dead session's token once it notices the link gone
        if "echo" not in await cil_client.bus.live_agents(timeout=0.5):
            break
        await asyncio.sleep(0.1)
    with pytest.raises(AssertionError, match=r"agents \['echo'\] of test are not up after 0.5 s"):
        await cil_client.wait_up("echo", timeout=0.5)


async def test_waiting_for_what_never_comes_says_what_it_waited_for(cil_agents, cil_client):
    await cil_agents.start(EchoAgent, "echo")
    pongs = cil_client.subscribe(PONG)
    with pytest.raises(AssertionError, match=r"message 1 on test/pong/\{agent\} did not come within 0.3 s"):
        await pongs.next(timeout=0.3)
    with pytest.raises(AssertionError, match="loop lag p99 of test/echo not under 1 ms"):
        assert_responsive({"test/echo": LoopLag(samples=10, p99_ms=5.0)}, p99_ms=1.0)
    with pytest.raises(AssertionError, match="no agent's loop lag was read"):
        assert_responsive({})


def test_free_ports_are_drawn_below_the_ephemeral_range_and_bind():
    """Below the range the OS hands out for port 0 and outgoing connections, so that nothing but
    another draw can take the port before the test's router binds it."""
    import socket

    from cil.testing.network import FREE_PORTS_FROM, ephemeral_ports, free_port

    ports = {free_port() for _ in range(20)}
    assert all(FREE_PORTS_FROM <= port < ephemeral_ports()[0] for port in ports), ports
    assert len(ports) > 15  # drawn at random, not one port again and again
    for port in ports:
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", port))
