"""A bounded soak (the short version of benchmarks/soak.py): demonstrations streamed as fast as
the memory learns them, a 100 Hz joint stream beside them; nothing lost, memory stays bounded."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.support.processes import REPO, child_env

pytestmark = [pytest.mark.reliability, pytest.mark.integration, pytest.mark.slow]


def test_short_soak_loses_nothing_and_stays_bounded():
    out = subprocess.run([sys.executable, "benchmarks/soak.py", "--demos", "150", "--joint-hz", "100"], cwd=REPO,
                         env=child_env(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["lost"] == 0 and result["duplicates"] == 0
    assert result["learned"] == 150
    assert result["consolidations"] > 0
    assert result["rss_growth_mb_memory"] < 25 and result["rss_growth_mb_perception"] < 25
