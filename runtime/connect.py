"""How a command-line tool joins a running system: its flags, its Zenoh settings, and why it could not.

Every tool that talks to a live system (``cil status``, ``cil record``, ``cil transfer``, a plugin's
own command) takes the same flags (``add_connection_args``) and opens its session with
``open_tool_session``. When that session reaches nobody, Zenoh only says "Unable to connect", or
nothing at all (a peer opens alone), whatever went wrong. ``no_link_reason`` finds out what did, by
probing each endpoint the way a link would go: is anything listening, does it speak TLS, does the
router's certificate verify against ``--tls-ca``, does the router ask for a client certificate or
refuse the one given; only past all of that is it the user and password. Each reason says the fix.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import ssl
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from cil.runtime.config import ConfigError, ZenohSettings, credentials_extra, tls_extra

_PROBE_S = 1.0  # how long a probe waits for a TCP connection or a TLS handshake
_ALERT_S = 0.5  # after a handshake: how long a router may take to send an alert (mutual TLS refused)
_LINK_POLL_S = 0.05


class NoLink(RuntimeError):
    """A tool's session reached no router or peer; the message says why and what to do."""


def add_connection_args(p: argparse.ArgumentParser, need_connect: bool = True) -> None:
    """The flags of every command that joins a running system."""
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


def zenoh_settings(args: argparse.Namespace) -> ZenohSettings:
    """The Zenoh settings ``add_connection_args``' flags describe."""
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
        password = os.environ.get(args.password_env)
        if not password:
            raise ConfigError(f"--user {args.user}: set the password in the environment variable {args.password_env}")
        extra.update(credentials_extra(args.user, password))
    if args.tls_ca or args.tls_cert or args.tls_key:
        extra.update(_tls_args(args))
    return ZenohSettings(mode=args.mode, connect=args.connect, extra=extra)


def _tls_args(args: argparse.Namespace) -> dict[str, Any]:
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


def open_tool_session(args: argparse.Namespace, link_timeout_s: float = 2.0) -> zenoh.Session:
    """A session on the system ``args`` name, linked to a router or peer within ``link_timeout_s``;
    raise ``NoLink`` saying why not (blocking: call it off an event loop).

    In client mode opening blocks until a router lets the session in, and Zenoh's own bound on that
    is 10 s (a TLS hello to a plain port waits for the router to drop it): here it is
    ``link_timeout_s``, as in peer mode, unless ``--zenoh connect/timeout_ms=...`` says otherwise."""
    from cil.runtime.agent import open_session

    settings = zenoh_settings(args)
    if settings.mode == "client" and "connect/timeout_ms" not in settings.extra:
        settings = settings.model_copy(update={"extra": {**settings.extra,
                                                         "connect/timeout_ms": round(link_timeout_s * 1000)}})
    try:
        session = open_session(settings)
    except zenoh.ZError:  # client mode: opening fails when no router lets it in
        raise NoLink(no_link_reason(args)) from None
    deadline = time.monotonic() + link_timeout_s
    while not (list(session.info.routers_zid()) or list(session.info.peers_zid())):
        if time.monotonic() > deadline:
            session.close()
            raise NoLink(no_link_reason(args))
        time.sleep(_LINK_POLL_S)
    return session


@dataclass(frozen=True)
class TlsFlags:
    """What the user gave for TLS: ``--tls-ca`` (None: nothing), ``--tls-cert`` and ``--tls-key``."""

    ca: Path | None = None
    cert: Path | None = None
    key: Path | None = None


def no_link_reason(args: argparse.Namespace) -> str:
    """Why a session on ``args.connect`` found no router or peer there, in the user's words."""
    tls = TlsFlags(args.tls_ca, args.tls_cert, args.tls_key)
    return "; ".join(endpoint_problem(ep, tls, args.user, args.password_env) for ep in args.connect)


def endpoint_problem(endpoint: str, tls: TlsFlags, user: str | None, password_env: str = "CIL_PASSWORD") -> str:
    """What stands between a client with these flags and the system at ``endpoint``, and the fix."""
    proto, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    host = host.strip("[]")
    if proto not in ("tcp", "tls") or not port.isdigit():
        return f"no link on {endpoint} (only tcp/ and tls/ endpoints can be probed for the reason)"
    try:
        socket.create_connection((host, int(port)), timeout=_PROBE_S).close()
    except OSError:
        return (f"could not connect to {endpoint}: nothing listens there (is the system running? "
                "`cil launch` prints its bus endpoint)")
    speaks_tls = _handshake(host, int(port), TlsFlags()) != "no TLS"
    if proto == "tcp" and speaks_tls:
        return (f"{endpoint} is a TLS port: connect to tls/{address} and pass --tls-ca PEM, the CA that signed "
                "the router's certificate")
    if proto == "tls":
        if not speaks_tls:
            return f"{endpoint} does not speak TLS: it is a plain Zenoh port, connect to tcp/{address}"
        if tls.ca is None:
            return (f"{endpoint} is TLS: pass --tls-ca PEM, the CA that signed the router's certificate "
                    "(and --tls-cert/--tls-key if the router asks for a client certificate)")
        problem = _handshake(host, int(port), tls)
        if problem is not None:
            return f"{endpoint}: {problem}"
    if user:
        return (f"authentication refused by {endpoint}: check --user and the password in {password_env}, "
                "and that the user is in the system's credentials file")
    return (f"connected to {endpoint} but the system refused the session: it may be secured "
            f"(pass --user and set the password in {password_env}) or not be a Zenoh endpoint")


def _handshake(host: str, port: int, tls: TlsFlags) -> str | None:
    """A TLS handshake as a Zenoh client with ``tls`` would make it: None when it holds, else what
    failed ("no TLS": the port does not answer a TLS hello). Without a CA nothing is verified."""
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    if tls.ca is None:
        context.check_hostname, context.verify_mode = False, ssl.CERT_NONE
    else:
        context.load_verify_locations(tls.ca)
    if tls.cert is not None and tls.key is not None:
        context.load_cert_chain(tls.cert, tls.key)
    try:
        with (socket.create_connection((host, port), timeout=_PROBE_S) as raw,
              context.wrap_socket(raw, server_hostname=host) as link):
            link.settimeout(_ALERT_S)
            try:
                link.recv(1)  # a router that refuses the client's certificate says so now, in an alert
            except TimeoutError:
                return None  # quiet: it waits for the Zenoh handshake, TLS holds
    except ssl.SSLCertVerificationError as exc:
        return (f"the router's certificate does not verify against --tls-ca {tls.ca} ({exc.verify_message}): "
                "pass the CA that signed it, and connect to the name or address its certificate names")
    except ssl.SSLError as exc:
        if exc.reason == "TLSV13_ALERT_CERTIFICATE_REQUIRED":
            return ("the router asks for a client certificate (mutual TLS): pass --tls-cert PEM and --tls-key PEM, "
                    "a certificate its CA signed")
        if exc.reason in ("TLSV1_ALERT_UNKNOWN_CA", "SSLV3_ALERT_BAD_CERTIFICATE", "TLSV1_ALERT_DECRYPT_ERROR"):
            return (f"the router refused the client certificate --tls-cert {tls.cert}: it is not signed by the "
                    "CA the router trusts")
        return f"TLS failed: {exc.reason or exc}"
    except OSError:  # timed out or closed while the router read the hello as a Zenoh frame
        return "no TLS"
    return None
