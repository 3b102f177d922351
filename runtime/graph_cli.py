"""`cil keys`, `cil echo`, `cil pub`, `cil call`: a system's catalog, and a live system's keys by hand.

`cil keys` prints the catalog of a config's classes, or with ``--connect`` the live one its agents
announce (``runtime.graph``). The other three talk to a running system, as ``ros2 topic echo/pub``
and ``ros2 service call`` do, and check what they send and receive against the JSON Schema the
live catalog holds for the key (a user's key like the project's own); a key nobody declares is
used as given. Publications follow the key's declared policy, as the bus does: congestion
control BLOCK unless droppable, an advanced publisher for a durable key.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import sys
import time
from pathlib import Path
from typing import Any

from cil.runtime.config import add_path_arg
from cil.runtime.connect import add_connection_args

#: how long a tool waits for the agents' infos (the live catalog)
CATALOG_TIMEOUT_S = 2.0
_LINK_SETTLE_S = 0.3  # after opening: let the link come up and declarations propagate


def register_keys(sub: Any) -> None:
    p = sub.add_parser("keys", help="the keys of a config's agents, or of a live system, with their schemas",
                       description="Print every key a system uses, from what its agent classes declare: of CONFIG "
                       "(shipped names or TOML files, several add up; default: default, its security.attach "
                       "classes included), or with --connect of the live system, from its agents' infos.")
    p.add_argument("configs", nargs="*", metavar="CONFIG", help="shipped config names or TOML files")
    p.add_argument("--json", action="store_true", help="the catalog as JSON, JSON Schemas whole")
    p.add_argument("--timeout", type=float, default=CATALOG_TIMEOUT_S, help="with --connect: seconds to wait for "
                   "the agents' infos (default: %(default)s)")
    add_path_arg(p, "the agent classes the configs name")
    add_connection_args(p, need_connect=False)
    p.set_defaults(run=run_keys)


def register_echo(sub: Any) -> None:
    p = sub.add_parser("echo", help="print what is published on a key of a live system, one JSON per line",
                       description="Subscribe to KEY (a key expression, namespace included, wildcards allowed) and "
                       "print each message as one line of JSON. A message that does not match its key's schema is "
                       "printed and reported on stderr. A durable KEY starts with what its publishers still hold.")
    p.add_argument("key", metavar="KEY",
                   help="a key expression, namespace included (`cil keys --connect` lists them); e.g. 'cil/**'")
    p.add_argument("--count", type=int, metavar="N", help="stop after N messages")
    p.add_argument("--timeout", type=float, metavar="S", help="stop after S seconds (exit 1 if --count was not met)")
    p.add_argument("--with-key", action="store_true", help='print {"key": KEY, "message": MESSAGE} per line')
    add_connection_args(p)
    p.set_defaults(run=run_echo)


def register_pub(sub: Any) -> None:
    p = sub.add_parser("pub", help="publish a message on a key of a live system",
                       description="Publish JSON on KEY, checked against the key's schema in the live catalog, "
                       "with the key's policy (BLOCK unless droppable; durable keys through an advanced publisher, "
                       "whose cache lives as long as this command).")
    p.add_argument("key", metavar="KEY", help="a concrete key, namespace included (`cil keys --connect` lists them)")
    p.add_argument("message", metavar="JSON", help="the message, e.g. '{\"n\": 1}' (fields with defaults may be "
                   "left out)")
    p.add_argument("--count", type=int, default=1, metavar="N", help="publish it N times (default: %(default)s)")
    p.add_argument("--rate", type=float, default=10.0, metavar="HZ", help="with --count: how often (default: "
                   "%(default)s)")
    p.add_argument("--wait", type=float, default=2.0, metavar="S", help="wait up to S seconds for a subscriber "
                   "first (default: %(default)s)")
    add_connection_args(p)
    p.set_defaults(run=run_pub)


def register_call(sub: Any) -> None:
    p = sub.add_parser("call", help="call a service of a live system and print its replies",
                       description="Query SERVICE with the JSON request, checked against its schema in the live "
                       "catalog, and print each reply as one line of JSON; an error reply goes to stderr.")
    p.add_argument("key", metavar="SERVICE", help="a service key, namespace included (`cil keys --connect` lists them)")
    p.add_argument("message", metavar="JSON", nargs="?", default="{}", help="the request (default: {})")
    p.add_argument("--timeout", type=float, default=10.0, metavar="S", help="seconds to wait for replies "
                   "(default: %(default)s)")
    add_connection_args(p)
    p.set_defaults(run=run_call)


# ---------------------------------------------------------------------------------------------- keys

def run_keys(args: argparse.Namespace) -> int:
    from cil.runtime.catalog import Catalog, CatalogError
    from cil.runtime.config import ConfigError, import_from, read_structure, system_classes
    from cil.runtime.config_files import resolve_config
    from cil.runtime.wire_doc import render, render_json

    if args.connect:
        if args.configs:
            raise ConfigError("keys takes CONFIG or --connect ENDPOINT, not both")
        linked = _open(args, "keys", args.timeout)
        if linked is None:
            return 1
        session, catalog, infos = linked
        session.close()
        if not infos:
            print(f"cil keys: no live agents in namespace {args.namespace!r} via {', '.join(args.connect)}",
                  file=sys.stderr)
            return 1
        namespace = args.namespace
    else:
        import_from(args.path or [Path.cwd()])  # a user's classes, as cil launch finds them
        classes = [c for name in (args.configs or ["default"]) for c in system_classes(read_structure(
            resolve_config(name)))]
        try:
            catalog, namespace = Catalog.of_classes(dict.fromkeys(classes)), "<ns>"
        except CatalogError as exc:
            raise ConfigError(f"{', '.join(args.configs or ['default'])}: {exc}") from exc
    print(render_json(catalog) if args.json else render(catalog, namespace))
    return 0


# ---------------------------------------------------------------------------------------------- echo

def run_echo(args: argparse.Namespace) -> int:
    import zenoh

    from cil.runtime.catalog import relative_key
    from cil.runtime.durable import DurableSubscriber

    linked = _open(args, "echo")
    if linked is None:
        return 1
    session, catalog, _ = linked
    samples: queue.SimpleQueue[zenoh.Sample] = queue.SimpleQueue()
    entry = catalog.find(relative_key(args.key, args.namespace))
    _hint(catalog, args.key, args.namespace, "topic")
    if entry is not None and entry.durable:
        subscriber: Any = DurableSubscriber(session, args.key, samples.put, depth=entry.depth)
    else:
        subscriber = session.declare_subscriber(args.key, samples.put)
    deadline = None if args.timeout is None else time.monotonic() + args.timeout
    printed = 0
    try:
        while args.count is None or printed < args.count:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                break
            try:
                sample = samples.get(timeout=min(left, 0.5) if left is not None else 0.5)
            except queue.Empty:
                continue
            if sample.kind != zenoh.SampleKind.PUT:
                continue
            key = str(sample.key_expr)
            message = _decoded(sample.payload.to_bytes(), key)
            if message is None:
                continue
            found = catalog.find(relative_key(key, args.namespace))
            if found is not None:
                _report("echo", key, _problems(found.message, message), found.message)
            print(json.dumps({"key": key, "message": message} if args.with_key else message), flush=True)
            printed += 1
    except KeyboardInterrupt:
        pass
    except BrokenPipeError:  # `cil echo ... | head`: the reader has what it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error when Python exits
        return 0
    finally:
        subscriber.undeclare()
        session.close()
    if args.count is not None and printed < args.count:
        print(f"cil echo: {printed} of {args.count} messages on {args.key} within {args.timeout} s", file=sys.stderr)
        return 1
    return 0


# ---------------------------------------------------------------------------------------------- pub

def run_pub(args: argparse.Namespace) -> int:
    import zenoh

    from cil.runtime.bus import await_subscribers, declare_topic_publisher
    from cil.runtime.catalog import relative_key
    from cil.runtime.config import ConfigError

    if "*" in args.key or "$" in args.key:
        raise ConfigError(f"pub needs a concrete key, got {args.key!r} (echo and call take wildcards)")
    message = _parsed(args.message)
    linked = _open(args, "pub")
    if linked is None:
        return 1
    session, catalog, _ = linked
    try:
        entry = catalog.find(relative_key(args.key, args.namespace))
        if entry is None:
            _hint(catalog, args.key, args.namespace, "topic")
            print(f"cil pub: no live agent declares {args.key}: sending it unchecked, congestion control BLOCK",
                  file=sys.stderr)
            publisher = session.declare_publisher(args.key, encoding=zenoh.Encoding.APPLICATION_JSON,
                                                  congestion_control=zenoh.CongestionControl.BLOCK)
        else:
            problems = _problems(entry.message, message)
            if problems:
                _report("pub", args.key, problems, entry.message)
                return 2
            publisher = declare_topic_publisher(session, entry, args.key)
        if not await_subscribers(session, args.key, time.monotonic() + args.wait):
            print(f"cil pub: nobody subscribes to {args.key} (waited {args.wait} s): sending anyway", file=sys.stderr)
        payload = json.dumps(message)
        for n in range(args.count):
            if n:
                time.sleep(1.0 / args.rate)
            publisher.put(payload)
        publisher.undeclare()
    finally:
        session.close()
    print(f"published {args.count} message{'s' if args.count != 1 else ''} on {args.key}")
    return 0


# ---------------------------------------------------------------------------------------------- call

def run_call(args: argparse.Namespace) -> int:
    import zenoh

    from cil.runtime.catalog import relative_key

    request = _parsed(args.message)
    linked = _open(args, "call")
    if linked is None:
        return 1
    session, catalog, _ = linked
    failed = answered = 0
    try:
        entry = catalog.find(relative_key(args.key, args.namespace), "service")
        if entry is None:
            _hint(catalog, args.key, args.namespace, "service")
            print(f"cil call: no live agent serves {args.key}: asking it unchecked", file=sys.stderr)
        else:
            problems = _problems(entry.request, request)
            if problems:
                _report("call", args.key, problems, entry.request)
                return 2
        replies = session.get(args.key, zenoh.handlers.FifoChannel(256), payload=json.dumps(request),
                              encoding=zenoh.Encoding.APPLICATION_JSON, timeout=args.timeout)
        for reply in replies:
            answered += 1
            if reply.ok is None:
                failed += 1
                error = reply.err.payload.to_bytes().decode("utf-8", errors="replace")
                print(f"cil call: {args.key} refused: {error}", file=sys.stderr)
                continue
            key = str(reply.ok.key_expr)
            message = _decoded(reply.ok.payload.to_bytes(), key)
            if message is None:
                failed += 1
                continue
            found = catalog.find(relative_key(key, args.namespace), "service") or entry
            if found is not None:
                _report("call", key, _problems(found.reply, message), found.reply)
            print(json.dumps(message), flush=True)
    finally:
        session.close()
    if not answered:
        print(f"cil call: no reply on {args.key} within {args.timeout} s (is its agent running?)", file=sys.stderr)
        return 1
    return 1 if failed else 0


# ---------------------------------------------------------------------------------------------- shared

def _open(args: argparse.Namespace, command: str, timeout: float = CATALOG_TIMEOUT_S):
    """A session on the system, its live catalog and its agents' infos, or None (said on stderr) when
    nothing is reached."""
    from cil.runtime.connect import NoLink, open_tool_session
    from cil.runtime.graph import live_catalog

    try:
        session = open_tool_session(args)
    except NoLink as exc:
        print(f"cil {command}: {exc}", file=sys.stderr)
        return None
    time.sleep(_LINK_SETTLE_S)  # linked: let the agents' declarations propagate
    catalog, infos = live_catalog(session, args.namespace, timeout)
    for problem in catalog.problems:
        print(f"cil {command}: {problem}", file=sys.stderr)
    return session, catalog, infos


def _hint(catalog, key: str, namespace: str, kind: str) -> None:
    """A key given without its namespace that would be a declared one with it: say so."""
    from cil.runtime.catalog import relative_key

    if relative_key(key, namespace) == key and catalog.find(key, kind) is not None:
        print(f"cil: {key} is outside namespace {namespace!r}; did you mean {namespace}/{key}?", file=sys.stderr)


def _parsed(text: str) -> Any:
    from cil.runtime.config import ConfigError

    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"JSON {text!r} does not parse: {exc}") from exc


def _decoded(payload: bytes, key: str) -> Any:
    try:
        return json.loads(payload)
    except ValueError:
        print(f"cil: {key}: a payload that is not JSON ({len(payload)} bytes): {payload[:60]!r}", file=sys.stderr)
        return None


def _problems(schema, message: Any) -> list[str]:
    """Where ``message`` breaks its JSON Schema, one line each (at most five)."""
    import jsonschema  # here, not at the top: 0.24 s to import, paid only by a command that checks a message

    errors = sorted(jsonschema.Draft202012Validator(schema.json_schema).iter_errors(message),
                    key=lambda e: list(map(str, e.absolute_path)))
    return [f"{e.json_path}: {e.message}" for e in errors[:5]]


def _report(command: str, key: str, problems: list[str], schema) -> None:
    if problems:
        print(f"cil {command}: {key}: not a {schema.name} version {schema.version}: {'; '.join(problems)}",
              file=sys.stderr)
