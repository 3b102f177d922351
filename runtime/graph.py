"""The live graph: a running system's catalog, from the ``AgentInfo`` each of its agents serves.

Every agent answers on ``<ns>/agents/<name>`` with its info, which carries what its class declares
and its messages' JSON Schemas; the union of those answers is the system's catalog
(``runtime.catalog``), as ROS 2's graph is its nodes' announcements. The Zenoh side is here; the
tools (`cil keys --connect`, `cil echo/pub/call`) ask until an agent answers or the timeout
passes, the recorder polls the same queries from its writer thread.
"""

from __future__ import annotations

import logging
import time

import zenoh
from pydantic import ValidationError

from cil.runtime.catalog import Catalog
from cil.runtime.schemas import AgentInfo, Empty, RuntimeKeys

log = logging.getLogger("cil.graph")

#: how many info replies a query buffers before Zenoh waits for the reader
_REPLIES = 256
#: how soon a query that found no agent at all is asked again
_ASK_AGAIN_S = 0.05


def ask_infos(session: zenoh.Session, namespace: str, agent: str = "*", timeout: float = 2.0) -> zenoh.Handler:
    """Ask ``agent`` (default: every agent) of ``namespace`` for its info; the replies arrive on the
    returned channel (``try_recv`` raises ``zenoh.ZError`` once the query has ended)."""
    key = f"{namespace}/" + RuntimeKeys.AGENT_INFO.suffix.format(agent=agent)
    return session.get(key, zenoh.handlers.FifoChannel(_REPLIES), payload=Empty().model_dump_json(),
                       encoding=zenoh.Encoding.APPLICATION_JSON, timeout=timeout)


def decode_info(reply: zenoh.Reply) -> AgentInfo | None:
    """An info reply's ``AgentInfo``; None (logged) for an error reply or one that does not decode
    (an agent of another version, or something else answering on its key)."""
    if reply.ok is None:
        return None
    try:
        return AgentInfo.model_validate_json(reply.ok.payload.to_bytes())
    except ValidationError as exc:
        log.warning("%s: not an agent info of this version (%s)", reply.ok.key_expr, exc.errors()[0]["msg"])
        return None


def live_infos(session: zenoh.Session, namespace: str, timeout: float = 2.0) -> list[AgentInfo]:
    """Every agent's info that answers within ``timeout``.

    A query that no agent answers is asked again until ``timeout`` has passed: a peer that has
    just linked to a router finds nothing until gossip links it to the agents (docs/wire.md), and
    on a loaded machine that takes longer than any fixed pause before the first query.
    """
    deadline = time.monotonic() + timeout
    while True:
        left = max(deadline - time.monotonic(), _ASK_AGAIN_S)
        infos = [info for info in map(decode_info, ask_infos(session, namespace, timeout=left)) if info is not None]
        if infos or time.monotonic() >= deadline:
            return infos
        time.sleep(_ASK_AGAIN_S)


def live_catalog(session: zenoh.Session, namespace: str, timeout: float = 2.0) -> tuple[Catalog, list[AgentInfo]]:
    """The catalog of what the live agents of ``namespace`` declare, and their infos."""
    infos = live_infos(session, namespace, timeout)
    return Catalog.of_infos(infos), infos
