"""Knowledge transfer over Zenoh: robots' memories under their own namespaces export and import
concepts; `cil transfer` moves them on one router and across two linked routers ("sites");
a raw zenoh client's bad document is refused and leaves the memory as it was; one it carries without
sequences makes the importer score as the exporter."""

from __future__ import annotations

import asyncio
import contextlib
import json
import sys

import pytest

from cil.agents.memory import ConceptMemory
from cil.agents.memory.agent import MemoryAgent
from cil.agents.memory.snapshots import SnapshotStore
from cil.behaviours.protocol import fold_plan
from cil.experiment.synthetic import synthetic_dataset
from cil.runtime.agent import open_session
from cil.runtime.bus import Bus
from cil.runtime.config import ZenohSettings
from cil.messages import ExportRequest, Keys, RecognizeRequest
from cil.runtime.wire import NDArray
from cil.testing import free_port
from tests.support.processes import CilProcess, child_env

pytestmark = [pytest.mark.integration]

JOINTS = ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll")
FIRST = {"angry", "unhappy"}


@pytest.fixture(scope="module")
def taught():
    """One fold split by concept between two memories, as the fleet's nao1 and nao2 are taught."""
    dataset = synthetic_dataset(per_action=10, seed=0)
    plan = fold_plan(dataset.action, 5, 0)[0]
    memories = (ConceptMemory(seed=0), ConceptMemory(seed=0))
    for i in plan.train_order:
        memories[dataset.effect[i] not in FIRST].observe(dataset.sequences[i], dataset.effect[i])
    return dataset, plan, memories


async def start_memory(agents, namespace: str, settings: ZenohSettings, memory: ConceptMemory | None) -> None:
    """A robot's memory agent under its own namespace, restored from its taught snapshot if any."""
    folder = agents.run_dir / namespace
    if memory is not None:
        SnapshotStore(folder).write(memory, {"episode": "taught", "demonstrations": 1, "joints": list(JOINTS),
                                             "processed": {}, "marks_done": []})
    await agents.start(MemoryAgent, "memory", MemoryAgent.Params(snapshot=folder, regenerate=False),
                       namespace=namespace, zenoh=settings)


async def cil_transfer(*args: str) -> tuple[int, str]:
    """`cil transfer` as a child process, awaited without blocking the agents on this loop."""
    proc = await asyncio.create_subprocess_exec(sys.executable, "-m", "cil.runtime.cli", "transfer", *args,
                                                env=child_env(), stdout=asyncio.subprocess.PIPE,
                                                stderr=asyncio.subprocess.STDOUT)
    out, _ = await asyncio.wait_for(proc.communicate(), 90)
    return proc.returncode, out.decode()


async def accuracy(bus: Bus, namespace: str, dataset, plan) -> float:
    right = 0
    for i in plan.test:
        reply = await bus.request(Keys.RECOGNIZE, RecognizeRequest(sequence=NDArray.from_numpy(dataset.sequences[i])),
                                  namespace=namespace, timeout=10)
        right += reply.effect == dataset.effect[i]
    return right / len(plan.test)


@contextlib.asynccontextmanager
async def tools_bus(agents):
    """The agents' Zenoh settings, a tool's session on them and its bus, closed afterwards."""
    peer = agents.settings()
    session = open_session(peer)
    bus = Bus(session, "tools", "test")
    try:
        yield peer, session, bus
    finally:
        await bus.close()
        session.close()


async def test_cil_transfer_merges_two_robots_into_a_third(agents, taught, endpoint):
    dataset, plan, (first, second) = taught
    async with tools_bus(agents) as (peer, session, bus):
        await start_memory(agents, "nao1", peer, first)
        await start_memory(agents, "nao2", peer, second)
        await start_memory(agents, "nao3", peer, None)
        code, out = await cil_transfer("--connect", endpoint, "--from", "nao1", "--to", "nao3")
        assert code == 0, out
        assert "nao3 knew: nothing" in out and "added angry, unhappy" in out.replace("unhappy, angry", "angry, unhappy")
        code, out = await cil_transfer("--connect", endpoint, "--from", "nao2", "--to", "nao3", "--sequences")
        assert code == 0, out
        assert "merged none" in out and "knows: " in out
        assert await accuracy(bus, "nao3", dataset, plan) == 1.0
        exported = await bus.request(Keys.MEMORY_EXPORT, ExportRequest(), namespace="nao3")
        assert exported.document["joints"] == list(JOINTS)  # nao3 was taught nothing: it adopts the joints
        assert exported.prototypes_per_effect == {**first.prototypes_per_effect(), **second.prototypes_per_effect()}

        # a raw zenoh client sends a document of another version: refused, memory unchanged
        bad = dict(exported.document, version=2)
        replies = await asyncio.to_thread(lambda: list(session.get(  # off the loop: the agents answer on it
            "nao3/memory/import", payload=json.dumps({"document": bad}), timeout=10)))
        assert replies and replies[0].err is not None
        assert "version 2 is not supported" in replies[0].err.payload.to_string()
        again = await bus.request(Keys.MEMORY_EXPORT, ExportRequest(), namespace="nao3")
        assert again.prototypes_per_effect == exported.prototypes_per_effect

        code, out = await cil_transfer("--connect", endpoint, "--from", "nao9", "--to", "nao3", "--timeout", "3")
        assert code == 1 and "cannot fetch concepts from 'nao9'" in out
        # a refusal reads as the reason, not as the error report's JSON with the request escaped inside
        code, out = await cil_transfer("--connect", endpoint, "--from", "nao1", "--to", "nao3", "--concepts", "bored")
        assert code == 1, out
        assert out.splitlines()[-1] == (
            "cil transfer: nao3/memory/import refused the request: cannot fetch concepts from 'nao1': "
            "nao1/memory/export refused the request: unknown effects ['bored']; this memory knows "
            f"{list(first.prototypes_per_effect())}"), out
        assert '\\"' not in out and '{"version"' not in out, out


async def test_a_raw_client_carries_a_document_without_sequences_and_the_importer_scores_as_the_exporter(
        agents, taught):
    """A program with zenoh alone fetches nao1's concepts (no sequences: prototypes carry their
    members' summary, exemplars their demonstration) and hands them to an empty nao5: nao5 answers
    every test demonstration with nao1's effect and score."""
    dataset, plan, (first, _) = taught
    async with tools_bus(agents) as (peer, session, bus):
        await start_memory(agents, "nao1", peer, first)
        await start_memory(agents, "nao5", peer, None)

        def raw(key: str, payload: dict) -> dict:
            replies = list(session.get(key, payload=json.dumps(payload), timeout=30))
            assert replies and replies[0].ok is not None, replies[0].err.payload.to_string()
            return json.loads(replies[0].ok.payload.to_string())

        document = (await asyncio.to_thread(raw, "nao1/memory/export", {"sequences": False}))["document"]
        assert all(e["sequences"] is None and e["summary"] is not None
                   for c in document["concepts"] for e in c["prototypes"])
        assert all(len(e["sequences"]) == 1 for c in document["concepts"] for e in c["exemplars"])
        imported = await asyncio.to_thread(raw, "nao5/memory/import", {"document": document})
        assert imported["prototypes_after"] == first.prototypes_per_effect()
        for i in plan.test:
            request = RecognizeRequest(sequence=NDArray.from_numpy(dataset.sequences[i]))
            theirs, ours = [await bus.request(Keys.RECOGNIZE, request, namespace=ns, timeout=10)
                            for ns in ("nao1", "nao5")]
            assert ours.effect == theirs.effect
            assert ours.log_likelihood == pytest.approx(theirs.log_likelihood, rel=1e-12)


async def test_cil_transfer_across_two_linked_routers(agents, taught):
    """Two sites, each a `cil router` on its own loopback address, linked router to router; every
    robot and the transfer tool connect only to their own site's router."""
    dataset, plan, (first, _) = taught
    site_a, site_b = f"tcp/127.0.0.2:{free_port('127.0.0.2')}", f"tcp/127.0.0.3:{free_port('127.0.0.3')}"
    router_a = CilProcess("router", "--listen", site_a)
    router_b = None
    session = None
    try:
        router_a.wait_for("router listening")
        # b's first link attempt finds a listening: when they start together it can fail, and the
        # retry comes 1-4 s later (2.7 s measured for an a started 8 s after b). One CI run got no
        # reply from nao1 across the link, possibly asked before it was up.
        router_b = CilProcess("router", "--listen", site_b, "--connect", site_a)
        router_b.wait_for("router listening")
        await start_memory(agents, "nao1", ZenohSettings(mode="client", connect=[site_a]), first)
        await start_memory(agents, "nao2", ZenohSettings(mode="client", connect=[site_b]), None)
        code, out = await cil_transfer("--mode", "client", "--connect", site_b, "--from", "nao1", "--to", "nao2",
                                       "--concepts", "angry")
        assert code == 0, out
        assert "nao2 knew: nothing" in out and "imported from nao1: added angry;" in out
        code, out = await cil_transfer("--mode", "client", "--connect", site_b, "--from", "nao1", "--to", "nao2")
        assert code == 0, out
        assert "imported from nao1: added unhappy;" in out
        session = open_session(ZenohSettings(mode="client", connect=[site_b]))
        bus = Bus(session, "tools", "test")
        try:
            dataset_first = [i for i in plan.test if dataset.effect[i] in FIRST]
            assert await accuracy(bus, "nao2", dataset, type(plan)([], dataset_first)) == 1.0
        finally:
            await bus.close()
    finally:
        if session is not None:
            session.close()
        for router in (router_b, router_a):
            if router is None:
                continue
            router.signal()
            with contextlib.suppress(Exception):
                router.wait(10)
