"""cil.testing: test your agents over real Zenoh with pytest, as cil's own tests do.

Installing cil installs the pytest plugin (``cil.testing.plugin``: fixtures ``cil_router``,
``cil_client``, ``cil_agents``, ``cil_endpoint``, ``cil_lag``); this package holds what the fixtures
hand out, for tests that build their own::

    from cil.testing import eventually

    async def test_echo_answers(cil_agents, cil_client):
        await cil_agents.start(EchoAgent, "echo")
        pongs = cil_client.subscribe(PONG)
        await cil_client.subscribed(PING)
        cil_client.publish(PING, Ping(n=1))
        assert (await pongs.next()).n == 2

docs/testing.md shows a whole example. The names below are imported when first used: pytest
loads the plugin in every run, and a suite that does not use it must not pay for Zenoh.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "Agents": "agents", "SpawnedAgent": "agents", "class_path": "agents",
    "RESPONSIVE_P99_MS": "lag", "LagRecord": "lag", "LagWatch": "lag", "assert_responsive": "lag", "lag_lines": "lag",
    "Client": "network", "Inbox": "network", "Router": "network", "eventually": "network",
    "free_endpoint": "network", "free_port": "network",
}
__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'cil.testing' has no attribute {name!r}")
    return getattr(importlib.import_module(f"cil.testing.{_WHERE[name]}"), name)
