"""The agent base class and the lifecycle every agent goes through.

An agent is a thin asyncio shell: in ``setup`` it declares what it listens to and serves, in
``run`` it does its job (the default serves until stopped; returning means the job is done),
in ``teardown`` it releases what it owns. ``serve_agent`` wraps that lifecycle around a Zenoh
session: it opens the session after the process started (never across fork), declares the
agent's liveliness token and info queryable, and on any exit, cancellation included,
undeclares everything and closes the session.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import importlib
import logging
import os
import signal
import socket
import time
from collections.abc import Awaitable, Callable
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import zenoh
from pydantic import BaseModel, ConfigDict, Field

from cil.runtime.bus import Bus
from cil.runtime.checks import Problem, ProblemsFound
from cil.runtime.interface import Interface
from cil.runtime.lag import LagProbe
from cil.runtime.rerun_sink import close_recording, open_recording
from cil.runtime.run_state import until_run_ends
from cil.runtime.schemas import AgentInfo, Empty, RunState, RuntimeKeys, Service, Topic
from cil.runtime.settings import RerunSettings, ZenohSettings, build_zenoh_config

R = TypeVar("R")
_VIEWER_LANE = "rerun"  # the thread that logs to Rerun (Agent.observe)


class NoParams(BaseModel):
    """Params of an agent that takes none: any field given is an error."""

    model_config = ConfigDict(extra="forbid")


class AgentContext(BaseModel):
    """Everything an agent gets from the launcher besides its params (JSON: crosses spawn)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    cls_path: str
    namespace: str
    zenoh: ZenohSettings
    rerun: RerunSettings = Field(default_factory=lambda: RerunSettings(sink="off"))
    run_dir: Path = Field(default_factory=Path.cwd)
    run_id: str = Field(default="cil", description="Rerun recording id shared by the run's agents")
    stop_with_run: bool = Field(default=False, description="stop when the run it joined finishes (<ns>/run/state): "
                                "an attached agent's, unless `cil attach --stay`")


class Agent:
    """Base of every agent. Subclasses set ``Params`` and override the lifecycle hooks."""

    Params: ClassVar[type[BaseModel]] = NoParams
    #: What the agent's code does on the bus (``Topic`` and ``Service`` objects, defined anywhere; the
    #: runtime adds its error key and info service). Anything else is refused by the bus when the
    #: code declares it; the system's catalog is made of these (runtime.catalog), the agent's info
    #: announces them, and under [security] the router's access control allows exactly these.
    publishes: ClassVar[tuple[Topic, ...]] = ()
    subscribes: ClassVar[tuple[Topic, ...]] = ()
    serves: ClassVar[tuple[Service, ...]] = ()
    calls: ClassVar[tuple[Service, ...]] = ()
    #: The worker threads the agent offloads to (``offload(..., lane=...)``), started with the agent.
    lanes: ClassVar[tuple[str, ...]] = ("work",)
    #: Modules ``setup`` imports (the agent's core and the robot, vision or learning libraries it
    #: needs). Not imported with the class, so that checking a config loads none of them; the
    #: runtime imports them on a worker thread before the agent is made, so that no loop, a
    #: loop-mate's included (``launch.processes`` single or namespace), waits for an import.
    imports: ClassVar[tuple[str, ...]] = ()

    def __init__(self, context: AgentContext, params: BaseModel, bus: Bus) -> None:
        self.context = context
        self.name = context.name
        self.params = params
        self.bus = bus
        self.log = bus.log
        self.started_at = time.time()
        #: this agent's Rerun stream, or None when the run logs nothing (see runtime.rerun_sink)
        self.rerun = open_recording(context.rerun, context.run_dir, context.name, context.run_id)
        self._stop = asyncio.Event()
        #: how late this agent's loop runs what is due, from when the agent is up (served in its info)
        self.lag = LagProbe()
        # Each lane's thread starts now, in start-up: a thread's start waits until it runs, which
        # held a loop for 0.05-0.13 s on a busy machine when the first job started it.
        names = self.lanes + ((_VIEWER_LANE,) if self.rerun is not None else ())
        self._lanes: dict[str, Executor] = {name: _started_lane(f"{self.name}-{name}") for name in names}

    @classmethod
    def check(cls, params: BaseModel) -> list[Problem]:
        """What stops ``params`` from working, found before any agent starts (``runtime.checks``):
        what the files they name hold, beyond the types and ranges ``Params`` checks. The default
        finds nothing. Runs in the launcher's process: quick, and no heavy library imported."""
        return []

    # ---- lifecycle hooks
    async def setup(self) -> None:
        """Declare subscriptions and services. Runs before the agent counts as up."""

    async def run(self) -> None:
        """Do the job. The default serves until asked to stop; returning ends the agent."""
        await self._stop.wait()

    async def teardown(self) -> None:
        """Release what ``setup`` and ``run`` acquired (the bus undeclares its own).

        Runs only after ``setup`` completed, so it may use everything ``setup`` made: an agent whose
        setup failed ends with that error alone (a setup that fails half-way releases what it took).
        """

    # ---- helpers for subclasses
    def stop(self) -> None:
        """Ask ``run`` to return (for agents that use the default ``run``)."""
        self._stop.set()

    async def offload(self, fn: Callable[..., R], *args: Any, lane: str = "work", **kwargs: Any) -> R:
        """Run CPU-heavy or blocking ``fn`` off the event loop, on the worker thread of ``lane``.

        Each lane is one thread, so jobs of a lane run in the order given (pybullet, for one,
        must stay on one thread); separate lanes run side by side, e.g. recognition stays
        quick while a consolidation occupies another lane. numpy, hmmlearn's kernels and
        pybullet release the GIL, so the loop keeps answering meanwhile.
        """
        executor = self._lanes.get(lane)
        if executor is None or lane == _VIEWER_LANE:
            raise ValueError(f"{type(self).__name__} offloads to lane {lane!r}, which is not among its lanes "
                             f"{self.lanes}: add it to the class's `lanes`")
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(executor, functools.partial(fn, *args, **kwargs))

    def observe(self, fn: Callable[..., Any], *args: Any) -> None:
        """Log to Rerun without waiting: ``fn(*args)`` on the agent's one viewer thread, in the
        order given; nothing when the run logs nothing.

        A Rerun call builds its archetype in Python: on the loop thread, a joint state's dozen
        calls held the body's loop for up to 0.3 s under load. The agent
        never needs the result, so it does not wait for it; a failure is logged, never raised.
        Pass arrays the caller will not change afterwards.
        """
        if self.rerun is None:
            return
        self._lanes[_VIEWER_LANE].submit(fn, *args).add_done_callback(self._observed)

    def _observed(self, done: Future) -> None:
        if not done.cancelled() and done.exception() is not None:
            self.log.warning("Rerun logging failed", exc_info=done.exception())

    def info(self) -> AgentInfo:
        """Who the agent is and what its class declares (with the JSON Schemas): the live catalog's part."""
        interface = self.bus.interface or Interface.of(type(self))
        return AgentInfo(name=self.name, cls=self.context.cls_path, pid=os.getpid(), host=socket.gethostname(),
                         started_at=self.started_at, uptime_s=time.time() - self.started_at,
                         declares=interface.declarations, loop_lag=self.lag.figures())

    def _release(self) -> None:
        self.lag.stop()
        viewer = self._lanes.pop(_VIEWER_LANE, None)
        for executor in self._lanes.values():
            executor.shutdown(wait=False, cancel_futures=True)
        if viewer is not None:  # what was logged reaches the recording before it closes
            viewer.shutdown(wait=True)
        close_recording(self.rerun)


def _started_lane(name: str) -> ThreadPoolExecutor:
    """A one-thread executor whose thread already runs."""
    executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix=name)
    executor.submit(int)
    return executor


def start_up_imports(agent_cls: type[Agent], context: AgentContext) -> None:
    """Import what the agent needs to start: its class's ``imports``, and Rerun when the run logs.

    Blocking (an import runs the module's code, and loading an extension holds the GIL): a process
    entry point calls it before its loop starts; ``serve_agent`` calls it on a worker thread for
    agents started on a loop that already serves others (imported modules cost nothing twice).
    """
    for name in agent_cls.imports + (("rerun",) if context.rerun.sink != "off" else ()):
        importlib.import_module(name)


def _declared(agent_cls: type[Agent]) -> Interface:
    """The class's interface with its declarations (and their JSON Schemas) built."""
    interface = Interface.of(agent_cls)
    _ = interface.declarations
    return interface


def open_session(settings: ZenohSettings) -> zenoh.Session:
    return zenoh.open(build_zenoh_config(settings))


async def serve_agent(agent_cls: type[Agent], context: AgentContext, params: BaseModel,
                      ready: Callable[[Agent], None] | None = None) -> RunState | None:
    """Run one agent's whole lifecycle on the current loop; always cleans up.

    ``ready(agent)`` is called once ``setup`` has declared everything (the launcher's "up"). With
    ``context.stop_with_run`` the agent's ``run`` is cancelled when the run it joined finishes;
    that run's state is returned (None: the agent finished on its own). Params its class's
    ``check`` refuses raise ``ProblemsFound`` before anything starts.
    """
    problems = agent_cls.check(params)
    if problems:
        raise ProblemsFound(f"agent {context.name!r}", problems)
    log = logging.getLogger(f"cil.agent.{context.name}")
    session = await asyncio.to_thread(open_session, context.zenoh)
    # what its info announces, JSON Schemas included, is built once and off the loop: built by the
    # first info query, it held a robot's loop (five agents' schemas) 0.1-0.3 s
    interface = await asyncio.to_thread(_declared, agent_cls)
    bus = Bus(session, context.namespace, context.name, interface=interface)
    agent: Agent | None = None
    set_up = False
    try:
        # off the loop, which other agents of the process may be serving on
        await asyncio.to_thread(bus.declare_publishers)
        await asyncio.to_thread(start_up_imports, agent_cls, context)
        agent = agent_cls(context, params, bus)

        async def answer_info(_: Empty) -> AgentInfo:
            return agent.info()

        bus.serve(RuntimeKeys.AGENT_INFO, answer_info, agent=context.name)
        await agent.setup()
        set_up = True
        bus.declare(session.liveliness().declare_token(f"{context.namespace}/" + RuntimeKeys.LIVELINESS.format(
            agent=context.name)))
        log.info("up")
        agent.lag.start(asyncio.get_running_loop())
        if ready is not None:
            ready(agent)
        if context.stop_with_run:
            ended = await until_run_ends(bus, agent.run(), log)
        else:
            await agent.run()
            ended = None
        log.info("finished")
        return ended
    finally:
        try:
            if set_up:
                await asyncio.shield(_teardown(agent, log))
        finally:
            await asyncio.shield(bus.close())
            await asyncio.to_thread(session.close)
            if agent is not None:
                agent._release()


def run_agent_process(agent_cls: type[Agent], context: AgentContext, params: BaseModel,
                      ready: Callable[[Agent], None] | None = None) -> RunState | None:
    """Serve one agent in this process until it finishes, the run it joined finishes (returned) or
    SIGTERM/SIGINT asks it to stop."""
    return run_until_stopped(lambda: serve_agent(agent_cls, context, params, ready))


def run_until_stopped(main: Callable[[], Awaitable[R]]) -> R | None:
    """Run ``main()`` on a new event loop until it returns (its result) or SIGTERM/SIGINT cancels
    it (None)."""

    async def guarded() -> R | None:
        task = asyncio.current_task()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, task.cancel)
        with contextlib.suppress(asyncio.CancelledError):
            return await main()
        return None

    return asyncio.run(guarded())


async def _teardown(agent: Agent, log: logging.Logger) -> None:
    try:
        await agent.teardown()
    except Exception:
        log.exception("teardown failed")
