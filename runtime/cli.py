"""`cil`: the command line of the conceptual-imitation runtime.

Argument parsing lives here only; every subcommand hands validated objects to the module that
does the work (launcher, attach, status, router, experiment, recording).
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
from cil.runtime.config import AgentSpec, ConfigError, ZenohSettings, load_config, parse_config
from cil.runtime.console import say

EPILOG = """\
examples:
  cil launch default                           one fold of the paper's experiment, live
  cil launch paper --out runs/p                all five folds
  cil launch --list                            the shipped configs (a path to a TOML file works too)
  cil attach agents.teacher.agent:TeacherAgent --connect tcp/127.0.0.1:7447 --name teacher2 \\
      --param id_prefix=t2- --param protocol=train_all --param announce_episodes=false
  cil status --connect tcp/127.0.0.1:7447      which agents are up, their class and uptime
  cil transfer --connect tcp/127.0.0.1:7447 --from nao1 --to nao3    nao3 learns what nao1 knows
  cil router --listen tcp/0.0.0.0:7447         a router for agents on several machines
  cil keys                                     every key expression and message schema
  cil launch default --record --out A          the run and its bus traffic, A/bus.mcap
  cil bag info A/bus.mcap                      what a recording holds, per key
  cil replay A/bus.mcap --connect tcp/127.0.0.1:7447 --speed 1    play it back (docs/recording.md)
"""


def _add_connection_args(p: argparse.ArgumentParser, need_connect: bool = True) -> None:
    p.add_argument("--connect", action="append", required=need_connect, default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint of the running system, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--namespace", default="cil", help="key namespace of the system (default: %(default)s)")
    p.add_argument("--mode", choices=("peer", "client"), default="peer",
                   help="Zenoh mode of this process (client: only through a router)")
    p.add_argument("--zenoh", action="append", default=[], metavar="PATH=JSON",
                   help="raw Zenoh config override, e.g. transport/link/tls/root_ca_certificate='\"ca.pem\"'")
    p.add_argument("--user", help="Zenoh user/password authentication: this process's user")
    p.add_argument("--password-env", default="CIL_PASSWORD", metavar="VAR",
                   help="environment variable holding the password (default: %(default)s)")
    p.add_argument("--tls-ca", type=Path, metavar="PEM", help="TLS: the CA that signed the router's certificate "
                   "(connect to tls/HOST:PORT endpoints)")
    p.add_argument("--tls-cert", type=Path, metavar="PEM", help="TLS: this client's certificate, for a router "
                   "that asks for one (mutual TLS)")
    p.add_argument("--tls-key", type=Path, metavar="PEM", help="TLS: the private key of --tls-cert")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cil", description="Conceptual imitation learning on Zenoh: a simulated NAO learns relational "
        "concepts from demonstrations and their emotional effects.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("launch", help="start every agent of a config and supervise them",
                       description="Start every agent of CONFIG (each in its own process by default), print "
                       "which are up, restart crashed ones, stop all on Ctrl-C/SIGTERM.")
    p.add_argument("config", nargs="?", help="a shipped config's name (default, paper: see --list) or a TOML file")
    p.add_argument("--list", action="store_true", help="name the configs shipped with cil and exit")
    p.add_argument("--out", type=Path, help="run folder (default: a new folder under runs/)")
    p.add_argument("--rerun", choices=("off", "save", "serve", "connect"), help="override the config's Rerun sink")
    p.add_argument("--processes", choices=("separate", "single", "namespace"), help="override launch.processes")
    p.add_argument("--record", action="store_true", help="record the bus to bus.mcap in the run folder "
                   "(as [record] enabled = true; see docs/recording.md)")

    p = sub.add_parser("attach", help="start one more agent that joins a running system",
                       description="Start one agent in this process and connect it to a running system.")
    p.add_argument("cls", metavar="package.module:Class", help="the agent class to run")
    p.add_argument("--name", help="agent name (default: --user, else the class name, lower case); under "
                   "[security] it must be the identity's name, whose liveliness and error keys it may use")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="agent param; VALUE is JSON if it parses, else a string; KEY may be dotted (a.b=1)")
    p.add_argument("--run-dir", type=Path, default=Path.cwd(), help="folder for the agent's files")
    _add_connection_args(p)

    p = sub.add_parser("status", help="list the live agents of a running system")
    p.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for answers")
    _add_connection_args(p)

    p = sub.add_parser("router", help="run a Zenoh router (zenohd is not on PyPI)",
                       description="A router-mode Zenoh session: agents in client mode reach each other "
                       "through it; several robots can share it under different namespaces.")
    p.add_argument("--listen", action="append", required=True, metavar="ENDPOINT", help="e.g. tcp/0.0.0.0:7447")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT", help="other routers")

    sub.add_parser("keys", help="print every key expression and message schema (the wire format)")
    _register_optional(sub)
    return parser


def _register_optional(sub: Any) -> None:
    """Subcommands that live with their feature (experiment, recording), when present."""
    import importlib

    for module_name in ("cil.experiment.cli", "cil.sim.cli", "cil.runtime.transfer", "cil.runtime.bag.cli"):
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue
        module.register(sub)


def parse_params(pairs: list[str]) -> dict[str, Any]:
    """``a.b=1`` -> ``{"a": {"b": 1}}``; values are JSON when they parse, strings otherwise."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"--param {pair!r}: expected KEY=VALUE")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        node = out
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def _zenoh_settings(args: argparse.Namespace) -> ZenohSettings:
    extra = {}
    for item in args.zenoh:
        path, sep, raw = item.partition("=")
        if not sep:
            raise ConfigError(f"--zenoh {item!r}: expected PATH=JSON")
        try:
            extra[path] = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"--zenoh {item!r}: value is not JSON ({exc})") from exc
    if args.user:
        import os

        from cil.runtime.config import credentials_extra

        password = os.environ.get(args.password_env)
        if not password:
            raise ConfigError(f"--user {args.user}: set the password in the environment variable {args.password_env}")
        extra.update(credentials_extra(args.user, password))
    if args.tls_ca or args.tls_cert or args.tls_key:
        extra.update(_tls_args(args))
    return ZenohSettings(mode=args.mode, connect=args.connect, extra=extra)


def _tls_args(args: argparse.Namespace) -> dict[str, Any]:
    from cil.runtime.config import tls_extra

    if args.tls_ca is None:
        raise ConfigError("--tls-cert/--tls-key need --tls-ca: the CA that signed the router's certificate")
    if (args.tls_cert is None) != (args.tls_key is None):
        raise ConfigError("--tls-cert and --tls-key go together")
    for flag, path in (("--tls-ca", args.tls_ca), ("--tls-cert", args.tls_cert), ("--tls-key", args.tls_key)):
        if path is not None and not path.is_file():
            raise ConfigError(f"{flag} {path}: no such file")
    plain = [ep for ep in args.connect if not ep.startswith("tls/")]
    if plain:
        raise ConfigError(f"--connect {plain}: with --tls-ca connect to tls/HOST:PORT endpoints")
    resolve = (lambda p: p.resolve() if p is not None else None)
    return tls_extra(resolve(args.tls_ca), resolve(args.tls_cert), resolve(args.tls_key),
                     mutual=args.tls_cert is not None)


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
    cfg = load_config(config_path)
    updates: dict[str, Any] = {}
    if args.rerun:
        updates["rerun"] = cfg.rerun.model_copy(update={"sink": args.rerun})
    if args.processes:
        updates["launch"] = cfg.launch.model_copy(update={"processes": args.processes})
    if args.record:
        updates["record"] = cfg.record.model_copy(update={"enabled": True})
    cfg = cfg.model_copy(update=updates)
    run_dir = args.out or _default_run_dir(config_path)
    result = asyncio.run(launch(cfg, run_dir.resolve(), out=say))
    return result.exit_code


def cmd_attach(args: argparse.Namespace) -> int:
    from cil.runtime.agent import AgentContext, run_agent_process
    from cil.runtime.config import RerunSettings, import_class, validate_agent_params
    from cil.runtime.interpreter import InterpreterPolicy

    name = args.name or args.user or args.cls.rpartition(":")[2].lower()  # under security: the identity
    raw = {"namespace": args.namespace, "agents": [{"name": name, "class": args.cls, "params": parse_params(args.param)}]}
    cfg = parse_config(raw, "cil attach")
    spec: AgentSpec = cfg.agents[0]
    params = validate_agent_params(spec, "cil attach", 0)
    context = AgentContext(name=name, cls_path=spec.cls, namespace=cfg.namespace, zenoh=_zenoh_settings(args),
                           rerun=RerunSettings(sink="off"), run_dir=args.run_dir.resolve())

    def attached(agent: object) -> None:
        ready(agent)
        say(f"attached: {name} ({spec.cls})")

    with InterpreterPolicy.of(cfg.launch).applied() as ready:  # as a launched agent's process
        run_agent_process(import_class(spec.cls), context, params, ready=attached)
    return 0


def _reachable(endpoint: str, timeout: float = 1.0) -> bool | None:
    """Whether a TCP endpoint accepts a connection; None for a protocol this cannot probe."""
    import socket

    proto, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    if proto not in ("tcp", "tls") or not port.isdigit():
        return None
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError:
        return False
    return True


def no_link_reason(endpoints: list[str], authenticating: bool) -> str:
    """Why a session opened on ``endpoints`` found no router or peer there, in the user's words."""
    closed = [ep for ep in endpoints if _reachable(ep) is False]
    if closed and len(closed) == len(endpoints):
        return (f"could not connect to {', '.join(closed)}: nothing listens there (is the system running? "
                "`cil launch` prints its bus endpoint)")
    if authenticating:
        return (f"authentication refused by {', '.join(endpoints)}: check --user and the password in "
                "--password-env, and that the user is in the system's credentials file")
    return (f"connected to {', '.join(endpoints)} but the system refused the session: it may be secured "
            "(pass --user and set the password in CIL_PASSWORD) or not be a Zenoh endpoint")


def cmd_status(args: argparse.Namespace) -> int:
    import zenoh

    from cil.runtime.agent import open_session
    from cil.runtime.bus import Bus
    from cil.runtime.schemas import AgentInfo, Empty, RuntimeKeys

    settings = _zenoh_settings(args)

    async def main() -> list[AgentInfo] | None:
        session = await asyncio.to_thread(open_session, settings)
        bus = Bus(session, args.namespace, "cil-status")
        try:
            await asyncio.sleep(0.3)  # let the link come up and declarations propagate
            if not list(session.info.routers_zid()) and not list(session.info.peers_zid()):
                return None
            live = await bus.live_agents(timeout=args.timeout)
            while True:  # a peer still linking to the others answers for some: ask until nothing new
                await asyncio.sleep(0.3)
                more = set(await bus.live_agents(timeout=args.timeout)) - set(live)
                if not more:
                    break
                live = sorted({*live, *more})
            infos = {i.name: i for i in await bus.request_all(
                RuntimeKeys.AGENT_INFO, Empty(), f"{args.namespace}/" + RuntimeKeys.AGENT_INFO.suffix.format(agent="*"),
                timeout=args.timeout)}
            return [infos.get(n) or AgentInfo(name=n, cls="?", pid=0, host="?", started_at=0, uptime_s=0)
                    for n in live]
        finally:
            await bus.close()
            await asyncio.to_thread(session.close)

    try:
        agents = asyncio.run(main())
    except zenoh.ZError:  # client mode: opening fails when no router lets it in
        agents = None
    if agents is None:
        print(f"cil status: {no_link_reason(args.connect, bool(args.user))}", file=sys.stderr)
        return 1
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


def cmd_keys(_: argparse.Namespace) -> int:
    from cil.runtime.wire_doc import render

    print(render())
    return 0


COMMANDS = {"launch": cmd_launch, "attach": cmd_attach, "status": cmd_status, "router": cmd_router,
            "keys": cmd_keys}


def main(argv: list[str] | None = None) -> int:
    """Run a ``cil`` command: as the program (``argv`` None: the command line), it also sets up the
    process's logging; called in a Python process with ``argv``, it leaves the caller's as it is."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if argv is None:
        logs.configure([logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)])
    handler = COMMANDS.get(args.command) or getattr(args, "run", None)
    try:
        return int(handler(args) or 0)
    except ConfigError as exc:
        print(f"cil {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
