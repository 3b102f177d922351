"""Run `cil` commands as real child processes and watch what they print."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

#: How long a launched system's agents may take to come up. When the 2-core machine runs several
#: suites at once (load 20+) they took 41-65 s (measured: body 41 s, memory 62 s, perception 63 s),
#: and waits of 60 s failed now and then; what the tests assert afterwards is unchanged.
STARTUP_S = 150


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH", "")) if p)
    env["PYTHONUNBUFFERED"] = "1"
    return env


class ChildProcess:
    """A command run from the checkout, with its merged output collected line by line."""

    def __init__(self, argv: list[str], cwd: Path = REPO, env: dict[str, str] | None = None,
                 new_session: bool = False) -> None:
        #: in a session of its own (``new_session``), a signal goes to every process it started
        #: (a shell and the command it runs), as a terminal's Ctrl-C does
        self.new_session = new_session
        self.proc = subprocess.Popen(argv, cwd=cwd, env={**child_env(), **(env or {})}, start_new_session=new_session,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def wait_for(self, pattern: str, timeout: float = 30.0, count: int = 1) -> list[re.Match]:
        """Block until ``pattern`` has matched ``count`` output lines; fail with the output."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while True:
            matches = [m for m in map(regex.search, list(self.lines)) if m]
            if len(matches) >= count:
                return matches
            if time.monotonic() > deadline or (self.proc.poll() is not None and not self._reader.is_alive()):
                raise AssertionError(f"no {count}x {pattern!r} in output:\n{self.output}")
            time.sleep(0.05)

    def signal(self, sig: int = signal.SIGTERM) -> None:
        if self.new_session:
            os.killpg(self.proc.pid, sig)
        else:
            self.proc.send_signal(sig)

    def wait(self, timeout: float = 30.0) -> int:
        code = self.proc.wait(timeout)
        self._reader.join(2)
        return code

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.signal(signal.SIGKILL)
            self.proc.wait(5)


class CilProcess(ChildProcess):
    """`python -m runtime.cli ARGS`."""

    def __init__(self, *args: str, cwd: Path = REPO, env: dict[str, str] | None = None) -> None:
        super().__init__([sys.executable, "-m", "cil.runtime.cli", *args], cwd, env)


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead for our purposes
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def run_cil(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cil.runtime.cli", *args], cwd=REPO, env=child_env(),
                          capture_output=True, text=True, timeout=timeout)
