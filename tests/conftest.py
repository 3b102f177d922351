"""Shared fixtures: real Zenoh sessions on 127.0.0.1, a free port each, multicast scouting off."""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import sys
from collections.abc import AsyncIterator, Callable, Iterator
from pathlib import Path
from typing import TypeVar

import pytest

from cil.runtime import interpreter, loopcheck
from cil.runtime.agent import Agent, AgentContext, open_session, serve_agent
from cil.runtime.config import LaunchSettings, ZenohSettings

REPO = Path(__file__).resolve().parents[1]
SLOW_CALLBACK_MS = 50
A = TypeVar("A", bound=Agent)


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(autouse=True)
def no_slow_callbacks(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory,
                      monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Integration tests fail when an agent's event loop ran a callback for 50 ms or more while the
    agent was up (runtime.loopcheck).

    Agent processes started by the test (cil launch, cil attach) inherit the environment and turn
    on asyncio's debug mode with that slow_callback_duration; agents the test runs on its own loop
    (``agents``) are timed there, the test's own code is not. Each slow callback is written to a
    file here.
    """
    if request.node.get_closest_marker("integration") is None:
        yield
        return
    folder = tmp_path_factory.mktemp("slow-callbacks")
    monkeypatch.setenv(loopcheck.ENV_MS, str(SLOW_CALLBACK_MS))
    monkeypatch.setenv(loopcheck.ENV_DIR, str(folder))
    yield
    reports = [line for report in sorted(folder.glob("*.txt")) for line in report.read_text().splitlines()
               if not line.startswith(" ")]
    if reports:
        text = "\n".join(report.read_text() for report in sorted(folder.glob("*.txt")))
        pytest.fail(f"{len(reports)} callback(s) held an agent's event loop for {SLOW_CALLBACK_MS} ms or more:\n"
                    + text[:8000], pytrace=False)


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def subprocess_env() -> dict[str, str]:
    """Environment for child processes: the repo importable, output unbuffered."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def cil() -> list[str]:
    """How to call the `cil` command from a test, with this interpreter."""
    return [sys.executable, "-m", "cil.runtime.cli"]


class AgentHarness:
    """Agents in this test's loop, each with its own Zenoh session, linked through one router
    session on a free port, as ``cil launch`` links them."""

    def __init__(self, endpoint: str, tmp_path: Path, namespace: str = "test") -> None:
        self.endpoint = endpoint
        self.tmp_path = tmp_path
        self.namespace = namespace
        self.tasks: list[asyncio.Task] = []
        self.router = open_session(ZenohSettings(mode="router", listen=[endpoint]))

    def settings(self) -> ZenohSettings:
        return ZenohSettings(connect=[self.endpoint])

    async def start(self, agent_cls: type[A], name: str, params=None, *, namespace: str | None = None,
                    zenoh: ZenohSettings | None = None) -> A:
        """Start an agent (in this harness's namespace and linked to its router unless told otherwise),
        wait until its setup is done, return the instance."""
        ready: asyncio.Future[Agent] = asyncio.get_running_loop().create_future()
        context = AgentContext(name=name, cls_path=f"{agent_cls.__module__}:{agent_cls.__name__}",
                               namespace=namespace or self.namespace, zenoh=zenoh or self.settings(),
                               run_dir=self.tmp_path)
        params = params if params is not None else agent_cls.Params()
        task = asyncio.create_task(serve_agent(agent_cls, context, params, ready=ready.set_result))
        self.tasks.append(task)
        done, _ = await asyncio.wait({ready, task}, timeout=10, return_when=asyncio.FIRST_COMPLETED)
        if task in done:
            task.result()  # re-raise the start-up error
        if ready not in done:
            raise AssertionError(f"agent {name} did not come up within 10 s")
        return ready.result()  # type: ignore[return-value]

    async def stop(self) -> None:
        for task in self.tasks:
            task.cancel()
        for task in self.tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self.router.close()


@pytest.fixture
async def agents(endpoint: str, tmp_path: Path) -> AsyncIterator[AgentHarness]:
    harness = AgentHarness(endpoint, tmp_path)
    loop = asyncio.get_running_loop()
    loopcheck.enable_from_env(loop, label="harness", agents_only=True)
    switch_s = sys.getswitchinterval()
    interpreter.set_gil_switch(LaunchSettings().gil_switch_ms)  # as in a launched agent's process
    try:
        yield harness
    finally:
        await harness.stop()
        loopcheck.disable(loop)
        sys.setswitchinterval(switch_s)


async def eventually(predicate: Callable[[], bool], timeout: float = 10.0, what: str = "condition") -> None:
    """Wait until ``predicate()`` holds; fail the test with ``what`` otherwise."""
    deadline = asyncio.get_running_loop().time() + timeout
    while not predicate():
        if asyncio.get_running_loop().time() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        await asyncio.sleep(0.02)
