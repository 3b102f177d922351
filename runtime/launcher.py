"""`cil launch`: start every agent of a config, supervise them, stop them cleanly.

The launcher opens one router-mode Zenoh session on the config's listen endpoints: agents (and
anything attached later with ``cil attach``) connect to it. Each agent runs in its own OS process
by default (forked from a fork server that has opened no Zenoh session, as one does not survive
``fork``; see ``process_context``), or all as tasks of the launcher's loop when
``launch.processes = "single"``. A crashed agent is restarted with
exponential backoff up to ``launch.restart.max_restarts`` while the others keep running.

How a run ends: an agent whose ``run()`` returns has *finished*. Agents marked
``ends_run = true`` in the config end the run once all of them have finished; without any, the
run lasts until SIGINT/SIGTERM. The launcher says so on ``<ns>/run/state`` (``running`` at the
start, ``finished`` and why at the end, before it stops its agents), so agents attached to the
run stop with it (``runtime.run_state``); with ``launch.stay`` (``cil launch --stay``) the agents still up
then serve on, unsupervised, until a signal (a fleet's memories to transfer from). Exit status: 0 when the run completed or was stopped by a
signal, 1 when an agent failed beyond its restarts or the run exceeded ``launch.max_run_s``.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import multiprocessing
import os
import signal
import socket
import time
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import zenoh

from cil.runtime import logs, rerun_sink
from cil.runtime.orphan import pidfds_work, stop_when_orphaned
from cil.runtime.agent import (AgentContext, open_session, run_agent_process, run_until_stopped, serve_agent,
                               start_up_imports)
from cil.runtime.bag.recorder import Recorder
from cil.runtime.catalog import Catalog
from cil.runtime.bus import Bus
from cil.runtime.access import Grant, access_control
from cil.runtime.config import (AgentSpec, ConfigError, SystemConfig, ZenohSettings, credentials_extra, import_class,
                                read_credentials, system_classes, tls_extra, validate_agent_params)
from cil.runtime.interface import Interface
from cil.runtime.interpreter import InterpreterPolicy
from cil.runtime.run_folder import RunFolder
from cil.runtime.schemas import RunState, RuntimeKeys

log = logging.getLogger("cil.launcher")

_POLL_S = 0.05


def free_tcp_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def concrete_endpoints(endpoints: list[str]) -> list[str]:
    """Replace port 0 by a free port: agents must be told a real address to connect to."""
    out = []
    for ep in endpoints:
        proto, _, address = ep.partition("/")
        host, _, port = address.rpartition(":")
        if proto in ("tcp", "udp", "tls") and port == "0":
            ep = f"{proto}/{host}:{free_tcp_port(host.strip('[]'))}"
        out.append(ep)
    return out


def cannot_listen(endpoints: list[str], exc: Exception) -> str:
    """Why the router could not open on ``endpoints``: what the OS says of each port, else Zenoh's words."""
    problems = []
    for ep in endpoints:
        proto, _, address = ep.partition("/")
        host, _, port = address.rpartition(":")
        if proto in ("tcp", "tls") and port.isdigit():
            try:
                with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
                    probe.bind((host.strip("[]"), int(port)))
            except OSError as err:
                problems.append(f"{ep}: {err.strerror}")
    if not problems:
        return f"cannot open the bus on {', '.join(endpoints)}: {exc}"
    return (f"cannot listen on {'; '.join(problems)} (another system on that port? `cil launch --listen "
            "tcp/127.0.0.1:0` picks a free one)")


def agent_settings(system: ZenohSettings, router_endpoints: list[str]) -> ZenohSettings:
    """Zenoh settings of an agent: the system's mode, connected to the launcher's router."""
    mode = "peer" if system.mode == "router" else system.mode
    return system.model_copy(update={"mode": mode, "listen": [], "connect": router_endpoints + system.connect})


# ---------------------------------------------------------------------------- runners

class Runner(Protocol):
    """How the supervisor sees an agent, whether it is a process or a task."""

    spec: AgentSpec

    @property
    def pid(self) -> int | None: ...
    async def start(self) -> None: ...
    def exit_code(self) -> int | None: ...
    async def stop(self, timeout: float) -> None: ...


#: What the agent processes' fork server imports before it forks any, besides the modules of the
#: agent classes it is given (``process_context``): the runtime, with Zenoh and pydantic.
FORK_SERVER_PRELOAD = ("cil.runtime.launcher",)
_preload = set(FORK_SERVER_PRELOAD)  # what the server imports when it starts, as asked so far


def process_context(modules: Iterable[str] = ()) -> multiprocessing.context.BaseContext:
    """How agent processes start: forked from a fork server where the OS has one and pidfds (by
    which an agent the server forked tells that its launcher has gone, runtime.orphan).

    The server is a fresh interpreter that opens no Zenoh session (one does not survive ``fork``),
    started with the first agent process (after ``--path`` is on ``sys.path``), having imported
    the runtime and the ``modules`` named until then (a launch names its agents' modules, which
    import what they share). Each agent then starts without importing them again: a spawned one
    spent 0.5-0.7 s of CPU on it, seven of them per launch. Elsewhere (Windows, macOS), each agent
    is spawned."""
    if "forkserver" not in multiprocessing.get_all_start_methods() or not pidfds_work():
        return multiprocessing.get_context("spawn")
    _preload.update(modules)
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(sorted(_preload))
    return context


def _prepare_agent_process(log_level: int, environ: dict[str, str], launcher_pid: int) -> None:
    """What an agent process sets up before its agents: its launcher's environment as it is now (a
    fork server's dates from the server's start), logging, and an end with its launcher."""
    os.environ.clear()
    os.environ.update(environ)
    logs.configure(log_level)
    stop_when_orphaned(launcher_pid)


def agent_process_main(spec_json: str, context_json: str, log_level: int, environ: dict[str, str],
                       launcher_pid: int, policy: InterpreterPolicy) -> None:
    """Entry point of an agent process."""
    _prepare_agent_process(log_level, environ, launcher_pid)
    spec = AgentSpec.model_validate_json(spec_json)
    context = AgentContext.model_validate_json(context_json)
    agent_cls = import_class(spec.cls)
    start_up_imports(agent_cls, context)  # before the loop: no loop waits for them
    with policy.applied() as ready:
        run_agent_process(agent_cls, context, validate_agent_params(spec, "<launcher>", 0), ready)


@dataclass
class ProcessRunner:
    """An agent in its own process (forked from the fork server, else spawned)."""

    spec: AgentSpec
    context: AgentContext
    policy: InterpreterPolicy  #: the config's, for the new interpreter
    process: multiprocessing.Process | None = None

    async def start(self) -> None:
        """Off the loop: the first start waits for the fork server's imports (0.4 s)."""
        self.process = self._new_process()
        await asyncio.to_thread(self.process.start)

    def _new_process(self) -> multiprocessing.Process:
        return process_context().Process(
            target=agent_process_main, name=f"cil-{self.spec.name}", daemon=False,
            args=(self.spec.model_dump_json(by_alias=True), self.context.model_dump_json(),
                  logging.getLogger().getEffectiveLevel(), dict(os.environ), os.getpid(), self.policy))

    def exit_code(self) -> int | None:
        return None if self.process is None else self.process.exitcode

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    async def stop(self, timeout: float) -> None:
        proc = self.process
        if proc is None or proc.exitcode is not None:
            return
        proc.terminate()
        deadline = time.monotonic() + timeout
        while proc.exitcode is None and time.monotonic() < deadline:
            await asyncio.sleep(_POLL_S)
        if proc.exitcode is None:
            log.warning("%s did not stop within %.1f s: killing it", self.process.name.removeprefix("cil-"), timeout)
            proc.kill()
            await asyncio.to_thread(proc.join, 1.0)


def group_process_main(specs_json: list[str], contexts_json: list[str], log_level: int, environ: dict[str, str],
                       launcher_pid: int, policy: InterpreterPolicy) -> None:
    """Entry point of a process that serves several agents (``launch.processes = "namespace"``)."""
    _prepare_agent_process(log_level, environ, launcher_pid)
    specs = [AgentSpec.model_validate_json(s) for s in specs_json]
    members = [(spec, import_class(spec.cls), AgentContext.model_validate_json(c),
                validate_agent_params(spec, "<launcher>", 0)) for spec, c in zip(specs, contexts_json)]
    for _, agent_cls, context, _ in members:  # before the loop: no agent of the group waits for another's
        start_up_imports(agent_cls, context)
    with policy.applied() as ready:
        run_until_stopped(lambda: serve_group(members, ready))


async def serve_group(members: list[tuple[AgentSpec, type, AgentContext, object]],
                      ready: Callable[[object], None] | None = None) -> None:
    """Serve agents side by side until those that end the run (else all) finish; one failure
    cancels the others and is raised, so the supervisor restarts the group. ``ready(agent)``:
    as ``serve_agent``'s, for each."""
    tasks = {asyncio.create_task(serve_agent(cls, context, params, ready), name=f"cil-{spec.name}"): spec
             for spec, cls, context, params in members}
    awaited = {t for t, spec in tasks.items() if spec.ends_run} or set(tasks)
    pending = set(tasks)
    try:
        while awaited & pending:
            done, pending = await asyncio.wait(pending, return_when=asyncio.FIRST_COMPLETED)
            for finished in done:
                if not finished.cancelled() and finished.exception() is not None:
                    raise finished.exception()
    finally:
        for task in pending:
            task.cancel()
        await asyncio.gather(*pending, return_exceptions=True)


@dataclass
class GroupRunner(ProcessRunner):
    """The agents of one namespace (one robot) as tasks of one process."""

    members: tuple[tuple[AgentSpec, AgentContext], ...] = ()

    def _new_process(self) -> multiprocessing.Process:
        return process_context().Process(
            target=group_process_main, name=f"cil-{self.context.namespace}", daemon=False,
            args=([spec.model_dump_json(by_alias=True) for spec, _ in self.members],
                  [context.model_dump_json() for _, context in self.members],
                  logging.getLogger().getEffectiveLevel(), dict(os.environ), os.getpid(), self.policy))


@dataclass
class TaskRunner:
    """An agent as a task of the launcher's own loop (``launch.processes = "single"``)."""

    spec: AgentSpec
    context: AgentContext
    ready: Callable[[object], None]  #: the launcher process's interpreter policy's
    task: asyncio.Task | None = None

    async def start(self) -> None:
        agent_cls = import_class(self.spec.cls)
        params = validate_agent_params(self.spec, "<launcher>", 0)
        self.task = asyncio.get_running_loop().create_task(serve_agent(agent_cls, self.context, params, self.ready),
                                                           name=f"cil-{self.spec.name}")

    def exit_code(self) -> int | None:
        if self.task is None or not self.task.done():
            return None
        if self.task.cancelled():
            return -signal.SIGTERM
        if self.task.exception() is not None:
            log.error("%s failed", self.spec.name, exc_info=self.task.exception())
            return 1
        return 0

    @property
    def pid(self) -> int | None:
        return os.getpid()

    async def stop(self, timeout: float) -> None:
        if self.task is None or self.task.done():
            return
        self.task.cancel()
        with contextlib.suppress(asyncio.CancelledError, TimeoutError, Exception):
            await asyncio.wait_for(self.task, timeout)


# ---------------------------------------------------------------------------- supervisor

@dataclass
class _Slot:
    runner: Runner
    restart: bool = True  # restart it when it crashes (every agent in it allows that)
    ends_run: bool = False  # it holds an agent marked ends_run
    restarts: int = 0
    restart_at: float | None = None
    state: str = "starting"  # starting | running | finished | failed | restarting


@dataclass
class LaunchResult:
    exit_code: int
    reason: str
    finished: list[str] = field(default_factory=list)
    restarts: dict[str, int] = field(default_factory=dict)
    completed: bool = False  #: the agents did all there is to do (a relaunch would find nothing left)

    @property
    def status(self) -> str:
        """How the run ended, for its folder: completed, stopped (resumable) or failed."""
        return "completed" if self.completed else "stopped" if self.exit_code == 0 else "failed"


class Launcher:
    """Starts, supervises and stops the agents of one config."""

    def __init__(self, config: SystemConfig, run_dir: Path, out=print) -> None:
        self.config = config
        self.run_dir = run_dir
        self.out = out
        default = "tls/127.0.0.1:0" if config.security.enabled and config.security.tls else "tcp/127.0.0.1:0"
        self.endpoints = concrete_endpoints(config.zenoh.listen or [default])
        self._stop_reason: str | None = None
        self._stopping = asyncio.Event()
        self.slots: dict[str, _Slot] = {}
        self.slot_of: dict[str, _Slot] = {}  # each agent's label -> the slot that runs it
        #: set once every agent of the config has been up (what a companion such as a replay waits for)
        self.all_up = asyncio.Event()
        self._seen_up: set[str] = set()

    def request_stop(self, reason: str) -> None:
        if self._stop_reason is None:
            self._stop_reason = reason
        self._stopping.set()

    async def run(self) -> LaunchResult:
        # its loop serves the run (and, in one process, every agent)
        with InterpreterPolicy.of(self.config.launch).applied() as ready:
            return await self._run(ready)

    async def _run(self, ready: Callable[[object], None]) -> LaunchResult:
        cfg = self.config
        router_settings = cfg.zenoh.model_copy(update={"mode": "router", "listen": self.endpoints})
        users = read_credentials(cfg.security.credentials) if cfg.security.enabled else {}
        if users:  # authenticate everyone who connects; each identity may do what its class declares
            router_settings = router_settings.model_copy(update={"extra": {
                **router_settings.extra, **self._router_security(users)}})
        try:
            session = await asyncio.to_thread(open_session, router_settings)
        except zenoh.ZError as exc:
            raise ConfigError(cannot_listen(self.endpoints, exc)) from None
        bus = Bus(session, cfg.namespace, "launcher")
        rerun_settings, server, recorder = cfg.rerun, None, None
        buses = [bus] + [Bus(session, ns, "launcher") for ns in sorted(  # presence in each robot's namespace
            {cfg.namespace_of(a) for a in cfg.agents} - {cfg.namespace})]
        ended = "the launcher failed"
        announced = False
        try:
            for watcher in buses:
                watcher.watch_agents(functools.partial(self._on_presence, watcher.namespace))
            self.out(f"bus: {', '.join(self.endpoints)}  namespace: {cfg.namespace}  run folder: {self.run_dir}")
            if cfg.record.enabled:  # on the router's own session, before any agent exists: nothing is missed
                recorder = Recorder(session, cfg.namespace, self.run_dir / cfg.record.path, cfg.record,
                                    {"config": cfg.model_dump_json(by_alias=True), "run_dir": str(self.run_dir)},
                                    catalog=Catalog.of_classes(system_classes(cfg)))
                recorder.start()
                self.out(f"record: {', '.join(recorder.patterns)} to {recorder.path}")
            self._announce(buses, "running")
            if cfg.rerun.sink == "serve":
                # on this thread: the server is told to die with the thread that started it
                server, url = rerun_sink.start_server(cfg.rerun.serve_port, cfg.rerun.serve_bind)
                rerun_settings = cfg.rerun.model_copy(update={"sink": "connect", "url": url})
                self.out(f"rerun: serving on {cfg.rerun.serve_bind}:{cfg.rerun.serve_port} until the run ends "
                         f"(open it with: rerun {url})")
            settings = agent_settings(cfg.zenoh, self.endpoints)
            process_context(spec.cls.partition(":")[0] for spec in cfg.agents)  # what its processes share
            groups: dict[str, list[tuple[AgentSpec, AgentContext]]] = {}
            for spec in cfg.agents:
                zenoh_settings = settings
                if users:  # through the router, so that its access control sees every message
                    zenoh_settings = settings.model_copy(update={
                        "mode": "client", "extra": {**settings.extra, **self._agent_security(spec, users)}})
                namespace = cfg.namespace_of(spec)
                run_dir = self.run_dir if namespace == cfg.namespace else self.run_dir / namespace
                context = AgentContext(name=spec.name, cls_path=spec.cls, namespace=namespace, zenoh=zenoh_settings,
                                       rerun=rerun_settings, run_dir=run_dir, run_id=self.run_dir.name)
                group = namespace if cfg.launch.processes == "namespace" else cfg.label(spec)
                groups.setdefault(group, []).append((spec, context))
            for label, members in groups.items():
                spec, context = members[0]
                policy = InterpreterPolicy.of(cfg.launch)
                if cfg.launch.processes == "namespace":
                    runner: Runner = GroupRunner(spec, context, policy, members=tuple(members))
                elif cfg.launch.processes == "separate":
                    runner = ProcessRunner(spec, context, policy)
                else:
                    runner = TaskRunner(spec, context, ready)
                slot = self.slots[label] = _Slot(runner, restart=all(s.restart for s, _ in members),
                                                 ends_run=any(s.ends_run for s, _ in members))
                self.slot_of.update({cfg.label(s): slot for s, _ in members})
                Path(context.run_dir).mkdir(parents=True, exist_ok=True)
                await runner.start()
            result = await self._supervise()
            ended = result.reason
            if cfg.launch.stay and not self._stopping.is_set():
                self._announce(buses, "finished", ended)
                announced = True
                await self._stay(result)
            return result
        finally:
            if not announced:  # before the agents stop: attached ones stop with them
                self._announce(buses, "finished", ended)
            await self._stop_all()
            if recorder is not None:
                self.out((await asyncio.to_thread(recorder.stop)).line())
            for watcher in buses[1:]:
                await watcher.close()
            await bus.close()
            await asyncio.to_thread(session.close)
            if cfg.rerun.sink == "save":
                await self._save_recording(self.run_dir / cfg.rerun.path)
            rerun_sink.stop_server(server)

    async def _stay(self, result: LaunchResult) -> None:
        """``launch.stay``: the run has ended; the agents still up serve on, unsupervised, until a signal."""
        up = [name for name, slot in self.slots.items() if slot.runner.exit_code() is None]
        self.out(f"run {result.reason}; its agents stay up until Ctrl-C (--stay): {', '.join(up) or 'none'}")
        await self._stopping.wait()

    def _announce(self, buses: list[Bus], phase: str, reason: str = "") -> None:
        """The run's state on ``<ns>/run/state`` of every namespace it runs (durable: who joins later
        learns it from the cache)."""
        state = RunState(phase=phase, run=self.run_dir.name, reason=reason)
        for bus in buses:
            bus.publish(RuntimeKeys.RUN_STATE, state)

    async def _save_recording(self, target: Path) -> None:
        """Merge the agents' parts into one file: tens of seconds for a long run, so say so first."""
        size = rerun_sink.parts_size(self.run_dir)
        if not size:
            return
        self.out(f"rerun: saving the recording ({size / 1e6:.0f} MB) to {target} ...")
        started = time.monotonic()
        if await asyncio.to_thread(rerun_sink.merge_parts, self.run_dir, target):
            self.out(f"rerun: recording saved in {time.monotonic() - started:.0f} s")
        else:
            self.out(f"rerun: could not merge the recording; its parts stay in {self.run_dir / rerun_sink.PARTS_DIR}")

    def _router_security(self, users: dict[str, str]) -> dict[str, object]:
        """The router's credentials, its access control (generated from the agents' classes) and TLS."""
        security, me = self.config.security, self.config.security.launcher_user
        grants = [Grant(spec.user, spec.name, Interface.of(import_class(spec.cls)))
                  for spec in self.config.agents if spec.user is not None]
        grants += [Grant(user, user, Interface.of(import_class(cls))) for user, cls in security.attach.items()]
        extra = {**credentials_extra(me, users[me], security.credentials),
                 "access_control": access_control(grants, security.readers, self.config.namespace)}
        if security.tls is not None:
            extra.update(tls_extra(security.tls.ca, security.tls.cert, security.tls.key, listen=True,
                                   mutual=security.tls.mutual))
        return extra

    def _agent_security(self, spec: AgentSpec, users: dict[str, str]) -> dict[str, object]:
        """An agent's credentials and, with TLS, the CA it trusts and its own certificate (mutual TLS)."""
        assert spec.user is not None
        extra: dict[str, object] = credentials_extra(spec.user, users[spec.user])
        system = self.config.security.tls
        if system is not None:
            own = spec.tls or system
            mutual = system.mutual
            extra.update(tls_extra(own.ca, own.cert if mutual else None, own.key if mutual else None,
                                   mutual=mutual))
        return extra

    async def _on_presence(self, namespace: str, name: str, alive: bool) -> None:
        if namespace != self.config.namespace:
            name = f"{namespace}/{name}"
        slot = self.slot_of.get(name)
        if alive:
            if slot is not None:
                slot.state = "running"
                self._seen_up.add(name)
                if self._seen_up >= set(self.slot_of):
                    self.all_up.set()
            pid = f" (pid {slot.runner.pid})" if slot is not None else " (attached)"
            self.out(f"up: {name}{pid}")
        else:
            self.out(f"down: {name}")

    async def _supervise(self) -> LaunchResult:
        cfg = self.config
        started = time.monotonic()
        enders = [label for label, slot in self.slots.items() if slot.ends_run]
        while not self._stopping.is_set():
            now = time.monotonic()
            if cfg.launch.max_run_s is not None and now - started > cfg.launch.max_run_s:
                return LaunchResult(1, f"run exceeded launch.max_run_s = {cfg.launch.max_run_s} s",
                                    restarts=self._restarts())
            for name, slot in self.slots.items():
                if slot.state == "restarting" and slot.restart_at is not None and now >= slot.restart_at:
                    slot.state, slot.restart_at = "starting", None
                    await slot.runner.start()
                    continue
                if slot.state not in ("starting", "running"):
                    continue
                code = slot.runner.exit_code()
                if code is None:
                    continue
                if code == 0:
                    slot.state = "finished"
                    self.out(f"finished: {name}")
                    continue
                policy = cfg.launch.restart
                if slot.restart and slot.restarts < policy.max_restarts:
                    delay = min(policy.backoff_s * 2 ** slot.restarts, policy.backoff_max_s)
                    slot.restarts += 1
                    slot.state, slot.restart_at = "restarting", now + delay
                    self.out(f"crashed: {name} (exit {code}); restart {slot.restarts}/{policy.max_restarts} "
                             f"in {delay:.1f} s")
                else:
                    slot.state = "failed"
                    self.out(f"failed: {name} (exit {code}) after {slot.restarts} restarts")
                    return LaunchResult(1, f"agent {name} failed", restarts=self._restarts())
            if enders and all(self.slots[n].state == "finished" for n in enders):
                return LaunchResult(0, "completed", finished=enders, restarts=self._restarts(), completed=True)
            if self.slots and all(s.state == "finished" for s in self.slots.values()):
                return LaunchResult(0, "every agent finished", finished=list(self.slots), restarts=self._restarts(),
                                    completed=True)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stopping.wait(), _POLL_S)
        return LaunchResult(0, self._stop_reason or "stopped", restarts=self._restarts())

    def _restarts(self) -> dict[str, int]:
        return {n: s.restarts for n, s in self.slots.items()}

    async def _stop_all(self) -> None:
        timeout = self.config.launch.shutdown_timeout_s
        await asyncio.gather(*(s.runner.stop(timeout) for s in self.slots.values()))


async def launch(config: SystemConfig, run_dir: Path, out=print,
                 beside: Callable[[Launcher], Awaitable[None]] | None = None) -> LaunchResult:
    """Run a config until it completes, fails or gets SIGINT/SIGTERM.

    ``beside(launcher)`` runs as a task next to the system (``cil replay --launch`` feeds it a
    recording); it is cancelled if still running when the run ends.
    """
    folder = RunFolder.claim(run_dir)
    if folder.previous is not None:
        out(f"resuming the run in {run_dir} (its last launch: {folder.previous.get('status', '?')})")
    launcher = Launcher(config, run_dir, out)
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, launcher.request_stop, f"stopped by {signal.Signals(sig).name}")
    companion = loop.create_task(beside(launcher)) if beside is not None else None
    result = LaunchResult(1, "the launcher failed")
    try:
        result = await launcher.run()
    finally:
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.remove_signal_handler(sig)
        if companion is not None:
            companion.cancel()
            await asyncio.gather(companion, return_exceptions=True)
        folder.end(result.status, result.reason)
    for line in output_lines(run_dir):
        out(line)
    out(f"run {result.reason}; exit {result.exit_code}")
    return result


#: What a run folder's top-level files are, by suffix, for the launcher's closing lines.
_OUTPUT_KINDS = {".md": "report", ".json": "results", ".png": "figure", ".rrd": "recording"}


def output_lines(run_dir: Path) -> list[str]:
    """One line per report, results file, figure and recording the run left in its folder."""
    files = sorted((p for p in run_dir.iterdir() if p.is_file() and p.suffix in _OUTPUT_KINDS),
                   key=lambda p: (list(_OUTPUT_KINDS).index(p.suffix), p.name))
    lines = []
    for path in files:
        kind = _OUTPUT_KINDS[path.suffix]
        hint = f"  (open it with: rerun {path})" if kind == "recording" else ""
        lines.append(f"{kind + ':':<11}{path}{hint}")
    return lines
