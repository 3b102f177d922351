"""TLS, tested: the launcher's router listens on tls/ only, with mutual TLS and user/password on
top, its certificate authority and every certificate made at test time. A plaintext client, one
whose certificate another CA signed, one with no certificate and one with no credentials are all
refused; an authorised client, over TLS, hands the memory demonstrations and they are learned;
`cil record` and `cil status` with --tls-ca, as a reader identity, record and list them."""

from __future__ import annotations

import asyncio
import signal

import numpy as np
import pytest
import zenoh

from cil.experiment.synthetic import gesture
from cil.runtime.agent import open_session
from cil.runtime.bus import Bus
from cil.runtime.config import ZenohSettings, credentials_extra, tls_extra
from cil.runtime.interface import Interface
from cil.messages import DemonstrationEvent, Keys
from cil.runtime.schemas import Empty
from cil.runtime.wire import NDArray
from cil.sim.nao_model import PERCEIVED_JOINTS
from tests.conftest import free_port
from tests.support.agents import Observer
from tests.support.certs import Authority
from tests.support.processes import STARTUP_S, CilProcess

pytestmark = [pytest.mark.reliability, pytest.mark.integration, pytest.mark.slow]

USERS = {"launcher": "l-secret", "memory": "m-secret", "observer": "o-secret", "ops": "ops-secret"}


def tls_config(tmp_path, port: int) -> None:
    (tmp_path / "credentials.txt").write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    (tmp_path / "tls.toml").write_text(f"""
namespace = "tls"
[zenoh]
listen = ["tls/127.0.0.1:{port}"]
[rerun]
sink = "off"
[security]
enabled = true
credentials = "credentials.txt"
attach = {{ observer = "tests.support.agents:Observer" }}
readers = ["ops"]
tls = {{ ca = "pki/cil-test-ca.pem", cert = "pki/router.pem", key = "pki/router.key", mutual = true }}

[[agents]]
name = "memory"
class = "cil.agents.memory.agent:MemoryAgent"
params = {{ regenerate = false }}
user = "memory"
tls = {{ ca = "pki/cil-test-ca.pem", cert = "pki/memory.pem", key = "pki/memory.key" }}
""")


def recorded(path, topic: str) -> int:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return sum(1 for _, channel, _ in make_reader(f).iter_messages() if channel.topic == topic)


def refused(settings: ZenohSettings) -> str:
    """The error of a session that cannot open (the router refused the link)."""
    try:
        session = open_session(settings)
    except zenoh.ZError as exc:
        return str(exc)
    session.close()
    return ""


async def test_tls_refuses_every_unauthorised_client_and_an_authorised_one_teaches(tmp_path):
    ca, rogue = Authority(tmp_path / "pki"), Authority(tmp_path / "rogue", "rogue CA")
    router, memory, observer_cert = ca.issue("router"), ca.issue("memory"), ca.issue("observer")
    intruder_cert = rogue.issue("observer")
    port = free_port()
    tls_config(tmp_path, port)
    endpoint = f"tls/127.0.0.1:{port}"
    system = CilProcess("launch", str(tmp_path / "tls.toml"), "--out", str(tmp_path / "run"))
    bus = None
    try:
        system.wait_for("up: memory", STARTUP_S)
        login = credentials_extra("observer", USERS["observer"])
        mtls = tls_extra(ca.ca, observer_cert.cert, observer_cert.key, mutual=True)
        attempts = {
            "plaintext": ZenohSettings(mode="client", connect=[f"tcp/127.0.0.1:{port}"], extra=login),
            "untrusted certificate": ZenohSettings(mode="client", connect=[endpoint], extra={
                **login, **tls_extra(ca.ca, intruder_cert.cert, intruder_cert.key, mutual=True)}),
            "no certificate": ZenohSettings(mode="client", connect=[endpoint], extra={**login, **tls_extra(ca.ca)}),
            "no credentials": ZenohSettings(mode="client", connect=[endpoint], extra=mtls),
            "wrong password": ZenohSettings(mode="client", connect=[endpoint], extra={
                **credentials_extra("observer", "guess"), **mtls}),
        }
        for what, settings in attempts.items():
            assert "Unable to connect" in await asyncio.to_thread(refused, settings), what

        # a reader records the namespace over TLS meanwhile (cil record as identity ops)
        tls_flags = ["--tls-ca", str(ca.ca), "--tls-cert", str(observer_cert.cert), "--tls-key", str(observer_cert.key)]
        record = CilProcess("record", "--connect", endpoint, "--namespace", "tls", "--mode", "client", "--user", "ops",
                            *tls_flags, "--out", str(tmp_path / "tls.mcap"), env={"CIL_PASSWORD": USERS["ops"]})
        record.wait_for("recording", 60)

        # the authorised client: CA, its own certificate, its credentials; learned over TLS
        session = open_session(ZenohSettings(mode="client", connect=[endpoint], extra={**login, **mtls}))
        bus = Bus(session, "tls", "observer", interface=Interface.of(Observer))
        await asyncio.sleep(0.5)
        rng = np.random.default_rng(3)
        for k, (action, effect) in enumerate([("strike_right", "angry"), ("heart_sign", "love")] * 3):
            score = await bus.request(Keys.MEMORY_LEARN, DemonstrationEvent(
                demo_id=f"tls-{k}", source="teacher", sequence=NDArray.from_numpy(gesture(action, rng)),
                joints=PERCEIVED_JOINTS, effect=effect, confidence=1.0, stamp_begin=0.0, stamp_end=3.0), timeout=60)
            assert score.demo_id == f"tls-{k}" and score.learned
        state = (await bus.request(Keys.SNAPSHOT, Empty(), timeout=20)).state
        assert state.demonstrations == 6 and {c.effect for c in state.concepts} == {"angry", "love"}

        await asyncio.sleep(1.0)
        record.signal(signal.SIGTERM)
        assert await asyncio.to_thread(record.wait, 30) == 0, record.output
        assert recorded(tmp_path / "tls.mcap", "tls/memory/scores") == 6, record.output

        # and the command line over TLS: a reader lists the agents
        status = CilProcess("status", "--connect", endpoint, "--namespace", "tls", "--mode", "client",
                            "--user", "ops", *tls_flags, env={"CIL_PASSWORD": USERS["ops"]})
        assert await asyncio.to_thread(status.wait, 60) == 0, status.output
        assert "memory" in status.output and "cil.agents.memory.agent:MemoryAgent" in status.output
    finally:
        if bus is not None:
            await bus.close()
            bus.session.close()
        system.signal(signal.SIGTERM)
        system.wait(15)
