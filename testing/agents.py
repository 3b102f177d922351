"""Agents a test runs against a router: on the test's own event loop, or each in a process of its own.

On the loop (``start``): the agent is an instance the test can look into (``agent.memory``), and
it is served exactly as a launched one is (``serve_agent``: own Zenoh session, setup, liveliness
token, info, teardown), with the interpreter policy of a launched agent's process. In a process
(``spawn``): what ``cil launch`` does for one agent (a spawned interpreter, a crash or SIGKILL of
its own, nothing shared with the test); the test sees it through the bus only.

Both kinds report their event loop's lag (``lag()``): the kit's pytest plugin lists each test's
figures at the end of the run.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel

from cil.runtime.agent import Agent, AgentContext, serve_agent
from cil.runtime.config import AgentSpec, LaunchSettings, ZenohSettings
from cil.runtime.interpreter import InterpreterPolicy
from cil.runtime.launcher import ProcessRunner
from cil.runtime.schemas import LoopLag
from cil.testing.network import Client, Router

A = TypeVar("A", bound=Agent)

#: how long a stopped process may take before it is killed (``launch.shutdown_timeout_s``'s default)
_STOP_S = LaunchSettings().shutdown_timeout_s


def class_path(agent_cls: type) -> str:
    """``package.module:Class`` of a class (what configs and ``cil attach`` name)."""
    return f"{agent_cls.__module__}:{agent_cls.__qualname__}"


class SpawnedAgent:
    """An agent in its own process, as ``cil launch`` runs one; ``stop``, ``kill`` or let the
    fixture stop it."""

    def __init__(self, name: str, namespace: str, runner: ProcessRunner) -> None:
        self.name = name
        self.namespace = namespace
        self._runner = runner

    @property
    def pid(self) -> int | None:
        return self._runner.pid

    @property
    def exit_code(self) -> int | None:
        """None while it runs; 0 when it finished, negative when a signal ended it."""
        return self._runner.exit_code()

    def kill(self) -> None:
        """SIGKILL: the agent ends with no teardown, as in a crash."""
        if self._runner.process is not None and self._runner.process.exitcode is None:
            self._runner.process.kill()

    async def wait(self, timeout: float = 30.0) -> int | None:
        """Wait until the process has ended (up to ``timeout`` s); its exit code (None: still running)."""
        if self._runner.process is not None:
            await asyncio.to_thread(self._runner.process.join, timeout)
        return self.exit_code

    async def stop(self, timeout: float = _STOP_S) -> None:
        """SIGTERM, then SIGKILL after ``timeout`` s."""
        await self._runner.stop(timeout)


class Agents:
    """The agents of one test, linked through its router (the ``cil_agents`` fixture).

    ``await cil_agents.start(EchoAgent, "echo")`` serves an agent on the test's loop and returns the
    instance once it is up; ``await cil_agents.spawn(EchoAgent, "echo")`` starts it in its own
    process and returns once it is up. Both take ``params`` (the class's ``Params`` or a dict),
    ``namespace`` (default the router's) and, on the loop, ``zenoh`` (other settings, e.g. a
    secured system's credentials). ``async with Agents(router, client, folder) as agents:`` holds
    a launched agent process's interpreter policy (``runtime.interpreter``) meanwhile and stops
    every agent at the end; the fixture does that around the test.
    """

    def __init__(self, router: Router, client: Client, run_dir: Path) -> None:
        self.router = router
        self.client = client
        self.run_dir = run_dir
        self.namespace = router.namespace
        self.endpoint = router.endpoint
        self.policy = InterpreterPolicy.of(LaunchSettings())  # what a launched agent's process holds
        #: each agent's serving task, in start order (on the loop); one that finishes is done
        self.tasks: list[asyncio.Task] = []
        self._on_loop: dict[str, Agent] = {}
        self._spawned: list[SpawnedAgent] = []
        self._ready: Callable[[Agent], None] = lambda agent: None  # the policy's, once entered
        self._policy = contextlib.ExitStack()

    async def __aenter__(self) -> "Agents":
        self._ready = self._policy.enter_context(self.policy.applied())
        return self

    async def __aexit__(self, *exc: object) -> None:
        try:
            await self.stop()
        finally:
            self._policy.close()

    def settings(self) -> ZenohSettings:
        """The Zenoh settings agents linked to the router use."""
        return self.router.settings()

    def _context(self, name: str, cls_path: str, namespace: str | None, zenoh: ZenohSettings | None) -> AgentContext:
        return AgentContext(name=name, cls_path=cls_path, namespace=namespace or self.namespace,
                            zenoh=zenoh or self.settings(), run_dir=self.run_dir)

    async def start(self, agent_cls: type[A], name: str, params: BaseModel | dict | None = None, *,
                    namespace: str | None = None, zenoh: ZenohSettings | None = None, timeout: float = 30.0) -> A:
        """Serve ``agent_cls`` as ``name`` on this loop; the instance, once its setup is done."""
        ready: asyncio.Future[Agent] = asyncio.get_running_loop().create_future()

        def up(agent: Agent) -> None:
            self._ready(agent)
            ready.set_result(agent)

        params = agent_cls.Params.model_validate(params if params is not None else {}) \
            if not isinstance(params, BaseModel) else params
        context = self._context(name, class_path(agent_cls), namespace, zenoh)
        task = asyncio.create_task(serve_agent(agent_cls, context, params, ready=up), name=f"cil-{name}")
        self.tasks.append(task)
        done, _ = await asyncio.wait({ready, task}, timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
        if task in done:
            task.result()  # re-raise the start-up error
            raise AssertionError(f"agent {name} ended during its start-up")
        if ready not in done:
            raise AssertionError(f"agent {name} did not come up within {timeout} s")
        agent = ready.result()
        self._on_loop[f"{context.namespace}/{name}"] = agent
        return agent  # type: ignore[return-value]

    async def spawn(self, agent_cls: type[Agent] | str, name: str, params: BaseModel | dict | None = None, *,
                    namespace: str | None = None, timeout: float = 60.0) -> SpawnedAgent:
        """Start ``agent_cls`` (a class, or ``package.module:Class``) as ``name`` in a process of its
        own; return once it is up. The class must be importable by a fresh interpreter (a module
        of an installed package, or one on ``sys.path``, which the new process inherits)."""
        path = agent_cls if isinstance(agent_cls, str) else class_path(agent_cls)
        if isinstance(params, BaseModel):
            params = params.model_dump(mode="json")
        spec = AgentSpec.model_validate({"name": name, "class": path, "params": params or {}})
        context = self._context(name, spec.cls, namespace, None)
        runner = ProcessRunner(spec, context, self.policy)
        spawned = SpawnedAgent(name, context.namespace, runner)
        self._spawned.append(spawned)
        await runner.start()
        try:
            await self.client.wait_up(name, timeout=timeout, namespace=context.namespace)
        except AssertionError:
            code = runner.exit_code()
            if code is not None:
                raise AssertionError(f"agent {name} ({path}) exited with {code} before it was up "
                                     "(its output is in the test's captured stderr)") from None
            raise
        return spawned

    async def lag(self) -> dict[str, LoopLag]:
        """Each running agent's event-loop lag so far, by ``<namespace>/<name>``."""
        figures = {label: agent.lag.figures() for label, agent in self._on_loop.items()}
        for spawned in self._spawned:
            if spawned.exit_code is None:
                with contextlib.suppress(Exception):  # it may be stopping
                    info = await self.client.info(spawned.name, namespace=spawned.namespace, timeout=2.0)
                    figures[f"{spawned.namespace}/{spawned.name}"] = info.loop_lag
        return figures

    async def stop(self) -> None:
        """Stop every agent: processes with SIGTERM (SIGKILL after 4 s), tasks by cancelling them."""
        await asyncio.gather(*(spawned.stop() for spawned in self._spawned))
        for task in self.tasks:
            task.cancel()
        for task in self.tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task

