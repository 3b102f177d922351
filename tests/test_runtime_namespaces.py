"""Several robots in one config: agents under their own namespaces, one process per namespace."""

from __future__ import annotations

import asyncio
import re

import pytest

from cil.runtime.bus import RequestError
from cil.runtime.config import ConfigError, parse_config
from cil.messages import Keys
from tests.support.agents import ECHO, Ping
from tests.support.processes import CilProcess
from tests.test_runtime_launch import write_config

ECHO_CLASS = "tests.support.agents:EchoAgent"


def test_a_name_may_repeat_in_another_namespace_only() -> None:
    cfg = parse_config({"namespace": "fleet", "agents": [
        {"name": "echo", "class": ECHO_CLASS}, {"name": "echo", "class": ECHO_CLASS, "namespace": "nao1"},
        {"name": "echo", "class": ECHO_CLASS, "namespace": "nao2"}]})
    assert [cfg.label(a) for a in cfg.agents] == ["echo", "nao1/echo", "nao2/echo"]
    assert [cfg.namespace_of(a) for a in cfg.agents] == ["fleet", "nao1", "nao2"]
    with pytest.raises(ConfigError, match=r"unique, repeated: \['nao1/echo'\]"):
        parse_config({"agents": [{"name": "echo", "class": ECHO_CLASS, "namespace": "nao1"}] * 2})
    with pytest.raises(ConfigError, match=r"agents\.0\.namespace: String should match pattern"):
        parse_config({"agents": [{"name": "echo", "class": ECHO_CLASS, "namespace": "nao 1"}]})


def test_security_refuses_agents_spread_over_namespaces(tmp_path) -> None:
    (tmp_path / "users.txt").write_text("launcher:a\nbob:b\n")
    with pytest.raises(ConfigError, match=r"protects the config's namespace 'cil' only; agents use \['nao1'\]"):
        parse_config({"security": {"enabled": True, "credentials": str(tmp_path / "users.txt")},
                      "agents": [{"name": "echo", "class": ECHO_CLASS, "namespace": "nao1", "user": "bob"}]})


@pytest.mark.integration
@pytest.mark.slow
async def _asked_once_served(client, namespace: str, agent: str, timeout: float = 5.0) -> Ping:
    """The echo's reply, asked again while nothing serves it yet: an agent whose process printed
    "up" may not have reached the client's session (one query ended after 0.0 s with no reply)."""
    deadline = asyncio.get_running_loop().time() + timeout
    while True:
        try:
            return await client.bus.request(ECHO, Ping(n=5), agent=agent, namespace=namespace, timeout=1.0)
        except RequestError:
            if asyncio.get_running_loop().time() > deadline:
                raise
            await asyncio.sleep(0.1)


async def test_one_process_per_namespace_serves_each_robot_under_its_own_keys(tmp_path, endpoint):
    agents = "".join(f"""
[[agents]]
name = "{name}"
namespace = "{ns}"
class = "{ECHO_CLASS}"
params = {{ offset = {offset} }}
""" for ns, name, offset in (("nao1", "a", 1), ("nao1", "b", 2), ("nao2", "a", 10)))
    agents += """
[[agents]]
name = "timer"
class = "tests.support.agents:FinishingAgent"
params = { after_s = 6.0 }
ends_run = true
"""
    from tests.test_runtime_launch import Client

    proc = CilProcess("launch", str(write_config(tmp_path, endpoint, agents, 'processes = "namespace"')),
                      "--out", str(tmp_path / "run"))
    client = Client(endpoint)
    try:
        ups = {m.group(1): int(m.group(2)) for m in proc.wait_for(r"up: (\S+) \(pid (\d+)\)", count=4, timeout=60)}
        assert set(ups) == {"nao1/a", "nao1/b", "nao2/a", "timer"}
        assert ups["nao1/a"] == ups["nao1/b"] != ups["nao2/a"] != ups["timer"]  # one process per namespace
        for ns, name, offset in (("nao1", "a", 1), ("nao1", "b", 2), ("nao2", "a", 10)):
            reply = await _asked_once_served(client, ns, name)
            assert (reply.n, reply.text) == (5 + offset, name)
        assert proc.wait(30) == 0, proc.output  # the timer's process finishing ends the run
        assert (tmp_path / "run" / "nao1").is_dir() and (tmp_path / "run" / "nao2").is_dir()
        assert re.search(r"^finished: test$", proc.output, re.M)  # the slot of the config's namespace
    finally:
        await client.close()
        proc.kill()
    assert Keys.MEMORY_IMPORT.key("nao2") == "nao2/memory/import"
