"""A run folder is one launch's at a time, and a completed run is not launched into again."""

from __future__ import annotations

import json
import os

import pytest

from cil.runtime.config import ConfigError
from cil.runtime.run_folder import STATE, RunFolder


def test_a_folder_in_use_is_refused_with_who_uses_it(tmp_path):
    first = RunFolder.claim(tmp_path / "run")
    assert first.previous is None
    with pytest.raises(ConfigError, match=rf"--out .*run: the folder is in use by the launch of pid {os.getpid()}"):
        RunFolder.claim(tmp_path / "run")
    first.end("stopped", "stopped by SIGTERM")
    again = RunFolder.claim(tmp_path / "run")  # released: a stopped run resumes
    assert again.previous is not None and again.previous["status"] == "stopped"
    again.end("failed", "agent memory failed")


def test_a_completed_run_is_refused_and_a_crashed_one_resumes(tmp_path):
    RunFolder.claim(tmp_path / "done").end("completed", "completed")
    record = json.loads((tmp_path / "done" / STATE).read_text())
    assert record["status"] == "completed" and record["pid"] == os.getpid() and "ended" in record
    with pytest.raises(ConfigError, match="holds a run that completed at .*delete the folder to run it again"):
        RunFolder.claim(tmp_path / "done")
    crashed = RunFolder.claim(tmp_path / "crashed")  # a launcher killed before it could end: still "running"
    os.close(crashed._lock_fd)
    resumed = RunFolder.claim(tmp_path / "crashed")
    assert resumed.previous is not None and resumed.previous["status"] == "running"
    resumed.end("completed", "completed")
