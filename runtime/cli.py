"""`cil`: the command line of the runtime.

Argument parsing lives here only; every subcommand hands validated objects to the module that
does the work (launcher, attach, status, router). The framework's own commands are here; the
others (recording, the experiment, transfer, a user's) are registered by the packages that own
them through the entry-point group ``cil.commands`` (``runtime.plugins``): this module imports
none of them.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import sys
import time
from pathlib import Path
from typing import Any

from cil.runtime import logs
from cil.runtime.config import (AgentSpec, ConfigError, ZenohSettings, add_path_arg, import_from, load_config,
                                parse_config)
from cil.runtime.connect import NoLink, add_connection_args, open_tool_session, zenoh_settings
from cil.runtime.console import EXIT_PIPE_CLOSED, exit_at_once, say, stdout_gone
from cil.runtime.plugins import register_commands

EPILOG = """\
examples:
  cil launch --list                            the configs installed packages ship (a TOML file's path works too)
  cil launch default --listen tcp/127.0.0.1:7447    run one, its bus on a port the others can name
  cil launch default --set launch.max_run_s=600    the same system, another value of its config
  cil status --connect tcp/127.0.0.1:7447      which agents are up, their class and uptime
  cil attach mine.agent:MyAgent --path ~/mine --connect tcp/127.0.0.1:7447 \\
      --name mine2 --param rate=2              one more agent, of a class of your own, joins the run
  cil router --listen tcp/0.0.0.0:7447         a router for agents on several machines
  cil keys                                     the default config's keys and message schemas
  cil keys --connect tcp/127.0.0.1:7447        the live system's, from its agents (a user's too)
  cil echo 'cil/errors/*' --connect tcp/127.0.0.1:7447 --count 3      print what is published
  cil call 'cil/agents/*' --connect tcp/127.0.0.1:7447               call a service (every agent's info)
  cil launch default --record --out A          the run and its bus traffic, A/bus.mcap
  cil bag info A/bus.mcap                      what a recording holds, per key
  cil COMMAND --help                           a command's own options and examples
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cil", description="cil: an event-driven robot-agent runtime on Eclipse Zenoh.\n\n"
        "Launch a system of agents from a config, attach more over the network, look at a live\n"
        "system and talk to it, record and replay its bus. The commands that installed packages\n"
        "add (entry points cil.commands) describe themselves.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("launch", help="start every agent of a config and supervise them",
                       description="Start every agent of CONFIG (each in its own process by default), print "
                       "which are up, restart crashed ones, stop all on Ctrl-C/SIGTERM.")
    p.add_argument("config", nargs="?", help="a shipped config's name (default, paper: see --list) or a TOML file")
    p.add_argument("--list", action="store_true", help="name the configs shipped with cil and exit")
    p.add_argument("--check", action="store_true", help="check CONFIG as a launch does before it starts any agent "
                   "(every field, and each agent's own checks of its params) and exit: 'ok', or the problems (exit 2)")
    p.add_argument("--out", type=Path, help="run folder (default: a new folder under runs/)")
    p.add_argument("--rerun", choices=("off", "save", "serve", "connect"), help="override the config's Rerun sink")
    p.add_argument("--processes", choices=("separate", "single", "namespace"), help="override launch.processes")
    p.add_argument("--record", action="store_true", help="record the bus to bus.mcap in the run folder "
                   "(as [record] enabled = true; see docs/recording.md)")
    p.add_argument("--listen", action="append", metavar="ENDPOINT", help="the bus's endpoint instead of the "
                   "config's zenoh.listen, e.g. tcp/127.0.0.1:7447 (repeatable; port 0: a free one)")
    p.add_argument("--stay", action="store_true", help="once the run has ended, keep the agents that are still up "
                   "serving until Ctrl-C (as launch.stay = true), e.g. a fleet's memories for cil transfer")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="settings",
                   help="a config value by its dotted name, e.g. launch.max_run_s=600 or shared.seed=3 (JSON values, else a "
                   "string; repeatable), checked as the file's own")
    add_path_arg(p, "the agent classes the config names")

    p = sub.add_parser("attach", help="start one more agent that joins a running system",
                       description="Start one agent in this process and connect it to a running system.")
    p.add_argument("cls", metavar="package.module:Class", help="the agent class to run: installed, or in the "
                   "current directory (or --path)")
    p.add_argument("--name", help="agent name (default: --user, else the class name, lower case); under "
                   "[security] it must be the identity's name, whose liveliness and error keys it may use")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="agent param; VALUE is JSON if it parses, else a string; KEY may be dotted (a.b=1)")
    p.add_argument("--run-dir", type=Path, default=Path.cwd(), help="folder for the agent's files")
    p.add_argument("--stay", action="store_true", help="keep running when the run it joined finishes "
                   "(default: stop with it, when its launcher says so on <ns>/run/state)")
    add_path_arg(p, "the class")
    add_connection_args(p)

    p = sub.add_parser("status", help="list the live agents of a running system")
    p.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for answers")
    add_connection_args(p)

    p = sub.add_parser("router", help="run a Zenoh router (zenohd is not on PyPI)",
                       description="A router-mode Zenoh session: agents in client mode reach each other "
                       "through it; several robots can share it under different namespaces.")
    p.add_argument("--listen", action="append", required=True, metavar="ENDPOINT", help="e.g. tcp/0.0.0.0:7447")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT", help="other routers")

    register_commands(sub)
    return parser


def json_or_text(raw: str) -> Any:
    """A command-line value: JSON when it parses (1, true, [..]), the text itself otherwise."""
    try:
        return json.loads(raw)
    except json.JSONDecodeError:
        return raw


def parse_params(pairs: list[str]) -> dict[str, Any]:
    """``a.b=1`` -> ``{"a": {"b": 1}}``; values are JSON when they parse, strings otherwise."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"--param {pair!r}: expected KEY=VALUE")
        value = json_or_text(raw)
        node = out
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def _default_run_dir(config_path: Path) -> Path:
    return Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{config_path.stem}"


def _config_summary(path: Path) -> str:
    """What a config runs: the first clause of its opening comment."""
    import re

    comment = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        comment.append(line.lstrip("# ").strip())
    return re.split(r"[:.;]\s", " ".join(comment) + " ", maxsplit=1)[0].strip()


def cmd_launch(args: argparse.Namespace) -> int:
    from cil.runtime.config_files import resolve_config, shipped_configs
    from cil.runtime.launcher import launch

    if args.list:
        for name, path in shipped_configs().items():
            print(f"{name:<12} {_config_summary(path)}  ({path})")
        return 0
    if args.config is None:
        raise ConfigError("launch needs CONFIG: a shipped config's name (cil launch --list) or a TOML file")
    config_path = resolve_config(args.config)
    import_from(args.path or [Path.cwd()])
    overrides: dict[str, Any] = {}
    for setting in args.settings:
        key, sep, raw = setting.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {setting!r}: expected KEY=VALUE, e.g. launch.max_run_s=600")
        overrides[key] = json_or_text(raw)
    if args.rerun:
        overrides["rerun.sink"] = args.rerun
    if args.processes:
        overrides["launch.processes"] = args.processes
    if args.record:
        overrides["record.enabled"] = True
    if args.listen:
        overrides["zenoh.listen"] = args.listen
    if args.stay:
        overrides["launch.stay"] = True
    cfg = load_config(config_path, overrides)  # every agent's own checks too: a ConfigError (exit 2) names each problem
    if args.check:
        print("ok")
        return 0
    run_dir = args.out or _default_run_dir(config_path)
    result = asyncio.run(launch(cfg, run_dir.resolve(), out=say))
    return result.exit_code


def cmd_attach(args: argparse.Namespace) -> int:
    import zenoh

    from cil.runtime.agent import AgentContext, run_agent_process
    from cil.runtime.config import RerunSettings, current_class_path, import_class, validate_agent_params
    from cil.runtime.connect import no_link_reason
    from cil.runtime.interpreter import InterpreterPolicy

    import_from(args.path or [Path.cwd()])
    agent_cls = import_class(current_class_path(args.cls))  # its own error, before any config's
    name = args.name or args.user or args.cls.rpartition(":")[2].lower()  # under security: the identity
    raw = {"namespace": args.namespace, "agents": [{"name": name, "class": args.cls, "params": parse_params(args.param)}]}
    cfg = parse_config(raw, "--param")
    spec: AgentSpec = cfg.agents[0]
    params = validate_agent_params(spec, "--param", 0)
    context = AgentContext(name=name, cls_path=spec.cls, namespace=cfg.namespace, zenoh=zenoh_settings(args),
                           rerun=RerunSettings(sink="off"), run_dir=args.run_dir.resolve(),
                           stop_with_run=not args.stay)

    open_tool_session(args).close()  # a system is there (else why not, e.g. a TLS step), in any mode

    def attached(agent: object) -> None:
        ready(agent)
        say(f"attached: {name} ({spec.cls})")

    with InterpreterPolicy.of(cfg.launch).applied() as ready:  # as a launched agent's process
        try:
            ended = run_agent_process(agent_cls, context, params, ready=attached)
        except zenoh.ZError:  # client mode: no router let it in
            raise NoLink(no_link_reason(args)) from None
    if ended is not None:
        say(f"stopped: {name}, as the run it joined finished ({ended.reason or 'no reason given'}; run "
            f"{ended.run}); cil attach --stay keeps an agent up")
    return 0


def cmd_status(args: argparse.Namespace) -> int:
    from cil.runtime.bus import Bus
    from cil.runtime.schemas import AgentInfo, Empty, RuntimeKeys

    async def main() -> list[AgentInfo]:
        session = await asyncio.to_thread(open_tool_session, args)
        bus = Bus(session, args.namespace, "cil-status")
        try:
            await asyncio.sleep(0.3)  # let declarations propagate
            deadline = time.monotonic() + args.timeout
            found: set[str] = set()
            while True:  # a peer still linking to the others finds some, or none yet: ask until nothing new
                more = set(await bus.live_agents(timeout=args.timeout)) - found
                found |= more
                if (found and not more) or time.monotonic() > deadline:  # nothing at all: only once time is up
                    break
                await asyncio.sleep(0.3)
            live = sorted(found)
            infos = {i.name: i for i in await bus.request_all(
                RuntimeKeys.AGENT_INFO, Empty(), f"{args.namespace}/" + RuntimeKeys.AGENT_INFO.suffix.format(agent="*"),
                timeout=args.timeout)}
            return [infos.get(n) or AgentInfo(name=n, cls="?", pid=0, host="?", started_at=0, uptime_s=0)
                    for n in live]
        finally:
            await bus.close()
            await asyncio.to_thread(session.close)

    agents = asyncio.run(main())
    if not agents:
        print(f"no live agents in namespace {args.namespace!r} via {', '.join(args.connect)}")
        return 1
    print(f"{'NAME':<16} {'CLASS':<44} {'HOST':<16} {'PID':>7} {'UPTIME':>9} {'LAG P99':>9}")
    for info in agents:  # lag: how late the agent's loop ran what was due (99th percentile, runtime/lag.py)
        print(f"{info.name:<16} {info.cls:<44} {info.host:<16} {info.pid:>7} {info.uptime_s:>8.1f}s "
              f"{info.loop_lag.p99_ms:>7.1f}ms")
    return 0


def cmd_router(args: argparse.Namespace) -> int:
    import signal
    import threading

    from cil.runtime.agent import open_session

    session = open_session(ZenohSettings(mode="router", listen=args.listen, connect=args.connect))
    print(f"router listening on {', '.join(args.listen)} (Ctrl-C to stop)", flush=True)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    stop.wait()
    session.close()
    return 0


COMMANDS = {"launch": cmd_launch, "attach": cmd_attach, "status": cmd_status, "router": cmd_router}


def main(argv: list[str] | None = None) -> int:
    """Run a ``cil`` command: as the program (``argv`` None: the command line), it also sets up the
    process's logging; called in a Python process with ``argv``, it leaves the caller's as it is."""
    command = "cil"
    try:
        args = build_parser().parse_args(argv)  # prints help and usage errors itself
        command = f"cil {args.command}"
        if argv is None:
            logs.configure([logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)])
        handler = COMMANDS.get(args.command) or args.run
        code = int(handler(args) or 0)
        if argv is None and getattr(args, "exit_at_once", False):
            exit_at_once(code)
        return code
    except ConfigError as exc:
        print(f"{command}: {exc}", file=sys.stderr)
        return 2
    except NoLink as exc:
        print(f"{command}: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # `cil bag info FILE | head`: the reader has gone, so end quietly
        stdout_gone()
        return EXIT_PIPE_CLOSED


if __name__ == "__main__":
    sys.exit(main())
