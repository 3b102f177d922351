"""zenoh-ros2-sdk (ROBOTIS's pure-Python rmw_zenoh client) as the other side of ROS 2 tests.

The sdk keeps one message registry and one Zenoh session per process (module globals): ``sdk_on``
makes both fresh for one test, with its .msg files from a local folder (``sdk_messages``) so that
it never reaches for the network, and closes its session after. The fixture ``sdk_port`` (this module
is a plugin of tests/conftest.py) does that around a test.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from zenoh_ros2_sdk import message_registry, session

from cil.sim.ros2_standin import sdk_messages
from cil.testing import Router


@contextmanager
def sdk_on(router_endpoint: str, messages: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """The sdk set up for the router at ``router_endpoint`` (tcp/127.0.0.1:PORT): yields PORT, the
    ``router_port`` its publishers and subscribers take. Multicast scouting off, domain 0."""
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    monkeypatch.delenv("ZENOH_SESSION_CONFIG_URI", raising=False)
    monkeypatch.setenv("ZENOH_CONFIG_OVERRIDE", "scouting/multicast/enabled=false")
    message_registry._registry = None
    message_registry.get_registry(str(messages))
    try:
        yield int(router_endpoint.rsplit(":", 1)[1])
    finally:
        if session.ZenohSession._instance is not None:
            session.ZenohSession._instance.close()
            session.ZenohSession._instance = None
        message_registry._registry = None


@pytest.fixture(scope="session")
def sdk_messages_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The sdk's .msg folder, made once per test process."""
    return sdk_messages(tmp_path_factory.mktemp("ros2_msgs"))


@pytest.fixture
def sdk_port(sdk_messages_folder: Path, cil_router: Router, monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """The router's port for the sdk, with the sdk's process-wide registry and session made fresh."""
    with sdk_on(cil_router.endpoint, sdk_messages_folder, monkeypatch) as port:
        yield port
