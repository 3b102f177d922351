"""Where an agent's Rerun data goes: chosen once per process, from the config's ``[rerun]``.

- ``save``: each agent writes ``rerun/<agent>.rrd`` in the run folder (one process cannot
  append to another's file); all share the run's recording id, and the launcher merges them
  into one ``recording.rrd`` at the end (``rerun rrd merge``).
- ``serve``: the launcher hosts a gRPC server; agents stream to it; open it with
  ``rerun rerun+http://127.0.0.1:<port>/proxy``.
- ``connect``: agents stream to a viewer or server already running at ``url``.
- ``off``: nothing is logged (and nothing is buffered).

Logging is a thin observer: agents call small functions (their ``viz`` module) that map one
message to one archetype. Time comes from the data, never the wall clock.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from runtime.config import RerunSettings

APPLICATION_ID = "cil"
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


def start_server(port: int) -> tuple[object, str]:
    """Host a gRPC server in this process (the launcher) for ``sink = "serve"``; its URL."""
    import rerun as rr

    rec = rr.RecordingStream(APPLICATION_ID)
    url = rec.serve_grpc(grpc_port=port)
    return rec, url
