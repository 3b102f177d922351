"""Where an agent's Rerun data goes: chosen once per process, from the config's ``[rerun]``.

- ``save``: each agent writes ``rerun/<agent>.rrd`` in the run folder (one process cannot
  append to another's file); all share the run's recording id, and the launcher merges them
  into one ``recording.rrd`` at the end (``rerun rrd merge``).
- ``serve``: the launcher starts a gRPC server (``rerun --serve-grpc``, on loopback unless
  ``serve_bind`` says otherwise) that stops with the run; agents stream to it; open it with
  ``rerun rerun+http://127.0.0.1:<port>/proxy``.
- ``connect``: agents stream to a viewer or server already running at ``url``.
- ``off``: nothing is logged (and nothing is buffered).

Logging is a thin observer: agents call small functions (their ``viz`` module) that map one
message to one archetype. Time comes from the data, never the wall clock.
"""

from __future__ import annotations

import ctypes
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from cil.runtime.settings import RerunSettings

APPLICATION_ID = "cil"
_PR_SET_PDEATHSIG = 1  # linux/prctl.h
PARTS_DIR = "rerun"


def open_recording(settings: RerunSettings, run_dir: Path, agent: str, recording_id: str):
    """A ``rerun.RecordingStream`` for this agent, or None when the sink is off."""
    if settings.sink == "off":
        return None
    import rerun as rr

    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    if settings.sink == "save":
        part = Path(run_dir) / PARTS_DIR / f"{agent}.rrd"
        part.parent.mkdir(parents=True, exist_ok=True)
        rec.save(part)
    else:  # serve (the launcher's server, url filled in by the launcher) or connect
        rec.connect_grpc(settings.url)
    return rec


def close_recording(rec) -> None:
    if rec is not None:
        rec.flush()
        rec.disconnect()


def rerun_cli() -> str | None:
    """The ``rerun`` executable that ships with rerun-sdk, next to this interpreter."""
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else shutil.which("rerun")


def parts_size(run_dir: Path) -> int:
    """Bytes of the agents' part files waiting to be merged."""
    return sum(p.stat().st_size for p in (Path(run_dir) / PARTS_DIR).glob("*.rrd"))


def merge_parts(run_dir: Path, target: Path) -> Path | None:
    """Merge the agents' part files into ``target``; keep the parts if the merge fails."""
    parts = sorted((Path(run_dir) / PARTS_DIR).glob("*.rrd"))
    cli = rerun_cli()
    if not parts or cli is None:
        return None
    result = subprocess.run([cli, "rrd", "merge", "-o", str(target), *map(str, parts)], capture_output=True, text=True)
    if result.returncode != 0:
        return None
    for part in parts:
        part.unlink()
    (Path(run_dir) / PARTS_DIR).rmdir()
    return target


def start_server(port: int, bind: str = "127.0.0.1", timeout: float = 10.0) -> tuple[subprocess.Popen, str]:
    """Start a gRPC server for ``sink = "serve"`` on ``bind:port``; the process and its URL.

    The SDK's own ``serve_grpc`` listens on every interface; the ``rerun`` executable takes a
    bind address, so the launcher runs that and stops it with the run (``stop_server``).
    """
    binary = _rerun_binary()
    proc = subprocess.Popen([binary, "--serve-grpc", "--bind", bind, "--port", str(port)], preexec_fn=_die_with_parent,
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    host = "127.0.0.1" if bind in ("0.0.0.0", "::") else bind
    deadline = time.monotonic() + timeout
    while True:
        try:
            socket.create_connection((host, port), timeout=0.2).close()
            break
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                stop_server(proc)
                raise RuntimeError(f"rerun server did not start on {bind}:{port} (is the port taken? "
                                   "set rerun.serve_port)") from None
            time.sleep(0.05)
    return proc, f"rerun+http://{host}:{port}/proxy"


def _rerun_binary() -> str:
    """The viewer binary itself: the ``rerun`` script would run it as a child that outlives a kill."""
    try:
        import rerun_cli as packaged  # not `rerun_cli`: that name would hide the function below
    except ImportError:
        binary = None
    else:
        binary = Path(packaged.__file__).with_name("rerun")
    if binary is not None and binary.exists():
        return str(binary)
    cli = rerun_cli()  # the script, which runs the binary as its child
    if cli is None:
        raise RuntimeError("rerun sink 'serve' needs the rerun executable (it ships with rerun-sdk)")
    return cli


def _die_with_parent() -> None:
    """In the child before exec (Linux): SIGTERM when the launcher dies, even by SIGKILL."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def stop_server(proc: subprocess.Popen | None) -> None:
    """Stop the server: SIGTERM, SIGKILL after 5 s."""
    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)
