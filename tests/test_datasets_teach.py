"""`cil teach` against a live memory agent on loopback: a CSV folder taught in two runs (the first
stopped after 4 with --limit) has each demonstration learned exactly once, the second run saying
"already learned" for the first 4; with no memory there it gives up with a clear error."""

from __future__ import annotations

import asyncio
import re
import sys

import pytest

from cil.agents.memory.agent import MemoryAgent
from cil.datasets.teach import demo_id
from cil.messages import Keys
from cil.runtime.schemas import Empty
from tests.support.datasets import recorded, write_csv_folder
from tests.support.processes import child_env

pytestmark = [pytest.mark.integration, pytest.mark.slow]


async def cil_teach(*args: str) -> tuple[int, str]:
    """`cil teach` as a child process, awaited without blocking the memory on this loop."""
    proc = await asyncio.create_subprocess_exec(sys.executable, "-m", "cil.runtime.cli", "teach", *args,
                                                env=child_env(), stdout=asyncio.subprocess.PIPE,
                                                stderr=asyncio.subprocess.STDOUT)
    out, _ = await asyncio.wait_for(proc.communicate(), 180)
    return proc.returncode, out.decode()


async def test_teach_stopped_half_way_then_again_learns_each_demonstration_once(agents, tmp_path):
    dataset = recorded()
    await agents.start(MemoryAgent, "memory", MemoryAgent.Params(regenerate=False, snapshot=tmp_path / "mem"))
    folder = write_csv_folder(dataset, tmp_path / "demos")
    connect = ("--connect", agents.endpoint, "--namespace", agents.namespace)

    code, first = await cil_teach(str(folder), *connect, "--limit", "4")
    assert code == 0, first
    assert first.count(": learned; score") == 4 and ": already learned" not in first, first
    assert f"teaching 4 to the memory of '{agents.namespace}'" in first
    code, second = await cil_teach(str(folder), *connect)
    assert code == 0, second
    assert second.count(": already learned (score") == 4 and second.count(": learned; score") == len(dataset) - 4
    assert re.search(rf"taught {len(dataset)}: {len(dataset) - 4} learned now \(\d+ recognised right before "
                     r"learning, \d+ wrong\), 4 already learned", second), second

    ids = [demo_id(x, effect, dataset.joints) for x, effect in zip(dataset.sequences, dataset.effect)]
    assert len(set(ids)) == len(dataset)
    lines = [line for line in second.splitlines() if re.match(r"\d+/\d+ ", line)]
    assert [line.split()[1] for line in lines] == ids  # one line per demonstration, in order, its stable id
    assert all("already learned" in line for line in lines[:4])
    state = (await agents.client.call(Keys.SNAPSHOT, Empty(), timeout=30)).state
    assert state.demonstrations == len(dataset)  # each learned exactly once
    assert sorted(c.effect for c in state.concepts) == sorted(set(dataset.effect))


async def test_teach_with_no_memory_there_gives_up_clearly(agents, tmp_path):
    folder = write_csv_folder(recorded(), tmp_path / "demos")
    code, out = await cil_teach(str(folder), "--connect", agents.endpoint, "--namespace", "nobody",
                                "--attempts", "2", "--timeout", "2")
    assert code == 1
    assert out.splitlines()[-1] == ("cil teach: no answer on nobody/memory/snapshot (asked 2 times, 2 s each): is the "
                                    "memory agent running in namespace 'nobody'? cil status --connect ENDPOINT lists "
                                    "the agents"), out


async def test_a_demonstration_the_memory_refuses_is_named(agents, tmp_path):
    await agents.start(MemoryAgent, "memory", MemoryAgent.Params(regenerate=False, snapshot=tmp_path / "mem"))
    folder = tmp_path / "demos"
    folder.mkdir()
    (folder / "labels.csv").write_text("file,effect\nshort.csv,happy\n")
    (folder / "short.csv").write_text("RShoulderPitch,RShoulderRoll,RElbowYaw,RElbowRoll\n0,0,0,0\n0,0,0,1\n")
    code, out = await cil_teach(str(folder), "--connect", agents.endpoint, "--namespace", agents.namespace)
    assert code == 1
    assert re.search(r"^cil teach: demonstration 1/1 teach-[a-z]+ \(happy, 2 frames\): test/memory/learn refused it: "
                     r".*sequence shape \[2, 4\]: need \(T, D\) with 5 <= T", out, re.MULTILINE), out
