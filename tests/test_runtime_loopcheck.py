"""The slow-callback check the integration tests rely on (runtime.loopcheck) really catches a
callback that holds the loop, in a process of its own as agents run, and nothing else."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from cil.runtime import loopcheck
from tests.support.processes import REPO, child_env

LOOP = """
import asyncio, time
from cil.runtime import loopcheck

async def main():
    assert loopcheck.enable_from_env()
    loop = asyncio.get_running_loop()
    loopcheck.starting("one")
    loop.call_soon(time.sleep, 0.2)          # before the agent is up: not counted
    await asyncio.sleep(0.3)
    time.sleep(0.2)                          # start-up in the step that ends with up(): not counted
    loopcheck.up()
    loop.call_soon(time.sleep, 0.2)          # blocks the loop: reported
    loop.call_soon(time.sleep, 0.005)        # short: not reported
    await asyncio.sleep(0.3)                 # waiting is not blocking: not reported
    loopcheck.starting("two")                # a second agent starts on the same loop:
    loop.call_soon(time.sleep, 0.2)          # its start-up holds the loop, not counted
    await asyncio.sleep(0.3)
    loopcheck.up()
    sum(i * i for i in range(3_000_000))     # computing on the loop: reported

asyncio.run(main())
"""


def run_checked(tmp_path: Path, threshold_ms: int) -> list[str]:
    env = {**child_env(), loopcheck.ENV_MS: str(threshold_ms), loopcheck.ENV_DIR: str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", LOOP], cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "Executing" not in out.stderr  # reported, not logged as well
    return [line for report in tmp_path.glob("*.txt") for line in report.read_text().splitlines()
            if not line.startswith(" ")]


def test_a_blocking_and_a_computing_callback_are_reported(tmp_path):
    reports = run_checked(tmp_path, 50)
    assert len(reports) == 2, reports
    assert "sleep" in reports[0] and "took 0.2" in reports[0]
    assert "main()" in reports[1]
    text = next(tmp_path.glob("*.txt")).read_text()
    assert "in <genexpr>" in text  # where the loop was computing


def test_nothing_is_reported_under_the_threshold(tmp_path):
    assert run_checked(tmp_path, 5000) == []
