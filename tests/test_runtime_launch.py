"""`cil launch`, `cil attach`, `cil status` and `cil router` as real processes on loopback."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import time
from pathlib import Path

import pytest

from cil.runtime.agent import open_session
from cil.runtime.bus import Bus
from cil.runtime.config import ZenohSettings
from tests.conftest import eventually, free_port
from tests.support.agents import ECHO, PING, PONG, Ping
from tests.support.processes import CilProcess, pid_alive, run_cil

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def write_config(tmp_path: Path, endpoint: str, agents: str, launch: str = "") -> Path:
    path = tmp_path / "system.toml"
    path.write_text(f"""
namespace = "test"
[zenoh]
listen = ["{endpoint}"]
[rerun]
sink = "off"
[launch]
{launch}
{agents}
""")
    return path


ECHO_AGENT = """
[[agents]]
name = "{name}"
class = "tests.support.agents:EchoAgent"
params = {{ offset = {offset} }}
"""


class Client:
    """A test-side Zenoh session + bus, connected to a running system."""

    def __init__(self, endpoint: str, mode: str = "peer") -> None:
        self.session = open_session(ZenohSettings(mode=mode, connect=[endpoint]))
        self.bus = Bus(self.session, "test", "test-client")

    async def close(self) -> None:
        await self.bus.close()
        self.session.close()


async def _echo_until_answer(client: Client, agent: str, n: int, timeout: float = 20.0) -> Ping:
    deadline = time.monotonic() + timeout
    while True:
        try:
            return await client.bus.request(ECHO, Ping(n=n), agent=agent, timeout=1.0)
        except Exception:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.1)


async def test_crashed_agent_is_restarted_while_others_keep_serving(tmp_path, endpoint):
    agents = ECHO_AGENT.format(name="steady", offset=1) + """
[[agents]]
name = "crasher"
class = "tests.support.agents:CrashingAgent"
params = { crashes = 2, after_s = 0.5 }
[[agents]]
name = "timer"
class = "tests.support.agents:FinishingAgent"
params = { after_s = 9.0 }
ends_run = true
"""
    cfg = write_config(tmp_path, endpoint, agents, "restart = { max_restarts = 3, backoff_s = 0.2 }")
    proc = CilProcess("launch", str(cfg), "--out", str(tmp_path / "run"))
    client = Client(endpoint)
    try:
        proc.wait_for(r"up: steady", 30)
        answers = []
        while not any("restart 2/3" in line for line in proc.lines):  # steady answers throughout the crashes
            answers.append((await _echo_until_answer(client, "steady", 1)).n)
            await asyncio.sleep(0.05)
        proc.wait_for(r"up: crasher", 30, count=3)
        third = await _echo_until_answer(client, "crasher", 7)
        assert third.text == "crasher:3"  # the third start serves
        assert answers and set(answers) == {2}
        assert proc.wait(30) == 0, proc.output
        assert "finished: timer" in proc.output and "run completed" in proc.output
    finally:
        proc.kill()
        await client.close()


async def test_agent_beyond_its_restarts_fails_the_run(tmp_path, endpoint):
    agents = """
[[agents]]
name = "crasher"
class = "tests.support.agents:CrashingAgent"
params = { crashes = 5, after_s = 0.1 }
"""
    cfg = write_config(tmp_path, endpoint, agents, "restart = { max_restarts = 1, backoff_s = 0.1 }")
    proc = CilProcess("launch", str(cfg), "--out", str(tmp_path / "run"))
    try:
        assert proc.wait(60) == 1
        assert "failed: crasher" in proc.output
    finally:
        proc.kill()


@pytest.mark.parametrize("processes", ["separate", "single"])
def test_sigterm_stops_every_process_within_5s(tmp_path, endpoint, processes):
    agents = ECHO_AGENT.format(name="a", offset=1) + ECHO_AGENT.format(name="b", offset=2)
    cfg = write_config(tmp_path, endpoint, agents, f'processes = "{processes}"')
    proc = CilProcess("launch", str(cfg), "--out", str(tmp_path / "run"))
    try:
        ups = proc.wait_for(r"up: (\w+) \(pid (\d+)\)", 60, count=2)
        pids = {int(m.group(2)) for m in ups}
        started = time.monotonic()
        proc.signal(signal.SIGTERM)
        assert proc.wait(10) == 0, proc.output
        assert time.monotonic() - started < 5.0
        assert not [p for p in pids if pid_alive(p)]
    finally:
        proc.kill()


@pytest.mark.parametrize("processes", ["separate", "namespace"])
def test_agents_stop_when_their_launcher_is_killed(tmp_path, endpoint, processes):
    """SIGKILL leaves the launcher no chance to stop its agents: they notice and stop themselves."""
    agents = ECHO_AGENT.format(name="a", offset=1) + ECHO_AGENT.format(name="b", offset=2)
    cfg = write_config(tmp_path, endpoint, agents, f'processes = "{processes}"')
    proc = CilProcess("launch", str(cfg), "--out", str(tmp_path / "run"))
    pids: set[int] = set()
    try:
        pids = {int(m.group(2)) for m in proc.wait_for(r"up: (\w+) \(pid (\d+)\)", 60, count=2)}
        assert proc.proc.pid not in pids  # the agents' own processes, not the launcher
        proc.signal(signal.SIGKILL)
        deadline = time.monotonic() + 5.0
        while [p for p in pids if pid_alive(p)] and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [p for p in pids if pid_alive(p)], f"agents {pids} outlived their launcher by 5 s"
    finally:
        proc.kill()
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


def test_a_second_launch_into_a_run_folder_is_refused_while_in_use_and_once_completed(tmp_path, endpoint):
    agents = ECHO_AGENT.format(name="a", offset=1) + """
[[agents]]
name = "timer"
class = "tests.support.agents:FinishingAgent"
params = { after_s = 3.0 }
ends_run = true
"""
    run_dir = str(tmp_path / "run")
    proc = CilProcess("launch", str(write_config(tmp_path, endpoint, agents)), "--out", run_dir)
    try:
        proc.wait_for(r"up: timer", 60)
        (tmp_path / "second").mkdir()  # the same agents on another port: only the folder is shared
        other = write_config(tmp_path / "second", f"tcp/127.0.0.1:{free_port()}", agents)
        busy = run_cil("launch", str(other), "--out", run_dir, timeout=30)
        assert busy.returncode == 2 and f"in use by the launch of pid {proc.proc.pid}" in busy.stderr, busy.stderr
        assert proc.wait(60) == 0, proc.output
    finally:
        proc.kill()
    started = time.monotonic()
    again = run_cil("launch", str(other), "--out", run_dir, timeout=30)
    assert again.returncode == 2 and "holds a run that completed" in again.stderr, again.stderr
    assert time.monotonic() - started < 15  # refused at once, not after launch.max_run_s


async def test_with_stay_the_agents_still_up_serve_after_the_run_ended_until_a_signal(tmp_path, endpoint):
    agents = ECHO_AGENT.format(name="a", offset=1) + """
[[agents]]
name = "timer"
class = "tests.support.agents:FinishingAgent"
ends_run = true
"""
    proc = CilProcess("launch", str(write_config(tmp_path, endpoint, agents)), "--out", str(tmp_path / "run"), "--stay")
    client = Client(endpoint)
    try:
        proc.wait_for("run completed; its agents stay up until Ctrl-C \\(--stay\\): a$", 60)
        assert (await _echo_until_answer(client, "a", 1)).n == 2  # served after the run ended
        stopped = await asyncio.to_thread(run_cil, "echo", "test/run/state", "--connect", endpoint, "--namespace",
                                          "test", "--count", "1", "--timeout", "20")
        assert '"phase": "finished"' in stopped.stdout and '"reason": "completed"' in stopped.stdout, stopped
        proc.signal(signal.SIGINT)
        assert await asyncio.to_thread(proc.wait, 20) == 0, proc.output
        assert proc.lines[-1] == "run completed; exit 0", proc.output
    finally:
        await client.close()
        proc.kill()


async def test_attach_shows_in_status_and_exchanges_messages(tmp_path, endpoint):
    cfg = write_config(tmp_path, endpoint, ECHO_AGENT.format(name="base", offset=1))
    system = CilProcess("launch", str(cfg), "--out", str(tmp_path / "run"))
    attached = None
    client = Client(endpoint)
    try:
        system.wait_for("up: base", 30)
        attached = CilProcess("attach", "tests.support.agents:EchoAgent", "--connect", endpoint,
                              "--namespace", "test", "--name", "extra", "--param", "offset=100")
        attached.wait_for("attached: extra", 30)
        system.wait_for(r"up: extra \(attached\)", 10)
        status = await asyncio.to_thread(run_cil, "status", "--connect", endpoint, "--namespace", "test")
        assert status.returncode == 0, status.stdout + status.stderr
        rows = {line.split()[0]: line.split() for line in status.stdout.splitlines()[1:]}
        assert rows["extra"][1] == "tests.support.agents:EchoAgent"
        assert rows["base"][1] == "tests.support.agents:EchoAgent"
        assert rows["extra"][-1].endswith("ms") and float(rows["extra"][-1].removesuffix("ms")) >= 0  # loop lag p99
        assert (await _echo_until_answer(client, "extra", 1)).n == 101
        # the attached agent also takes part in pub/sub with the launched one
        pongs: list[Ping] = []

        async def on_pong(msg: Ping) -> None:
            pongs.append(msg)

        client.bus.subscribe(PONG, on_pong, key="test/test/pong/*")
        await asyncio.sleep(0.3)
        client.bus.publish(PING, Ping(n=5))
        await eventually(lambda: len(pongs) >= 2, what="pongs from base and extra")
        assert sorted(p.n for p in pongs) == [6, 105]
    finally:
        if attached is not None:
            attached.signal(signal.SIGTERM)
            assert attached.wait(10) == 0
        system.signal(signal.SIGTERM)
        system.wait(10)
        await client.close()


async def test_client_mode_agents_talk_through_cil_router(endpoint):
    router = CilProcess("router", "--listen", endpoint)
    echo = None
    client = None
    try:
        router.wait_for("router listening", 20)
        echo = CilProcess("attach", "tests.support.agents:EchoAgent", "--connect", endpoint, "--mode", "client",
                          "--namespace", "test", "--name", "remote", "--param", "offset=3")
        echo.wait_for("attached: remote", 30)
        client = Client(endpoint, mode="client")
        pongs: list[Ping] = []

        async def on_pong(msg: Ping) -> None:
            pongs.append(msg)

        client.bus.subscribe(PONG, on_pong, key="test/test/pong/remote")
        await asyncio.sleep(0.5)
        client.bus.publish(PING, Ping(n=1))
        await eventually(lambda: pongs, what="a pong through the router")
        assert pongs[0].n == 4
        assert (await _echo_until_answer(client, "remote", 10)).n == 13
    finally:
        for proc in (echo, router):
            if proc is not None:
                proc.signal(signal.SIGTERM)
                proc.wait(10)
        if client is not None:
            await client.close()
