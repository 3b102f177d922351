"""An agent of one's own, in a folder outside the checkout, attached with the installed `cil`: found
with --path or from its folder, and told where it was looked for when it is not found; attached
agents stop when the run they joined finishes (the launcher's <ns>/run/state), unless --stay, and
`cil record --until-finished` ends with it; a secured system lets every identity follow the run's
state and loads its `[security] attach` class from `cil launch --path`."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cil.runtime.bag.mcapio import iter_messages
from cil.runtime.schemas import RunState
from tests.conftest import free_port
from tests.support.processes import ChildProcess, CilProcess, child_env, pid_alive

pytestmark = [pytest.mark.integration, pytest.mark.slow]

#: The installed command, as a user runs it: its interpreter does not put the working directory on
#: sys.path (`python -m` would), so finding a class in it is cil's doing.
CIL = shutil.which("cil", path=str(Path(sys.executable).parent)) or "cil"

USER_AGENT = '''
from cil.runtime.agent import Agent


class CountAgent(Agent):
    """Serves until stopped: what the user's agent needs to be here."""
'''


def user_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "mine"
    (folder / "tallyx").mkdir(parents=True)
    (folder / "tallyx" / "__init__.py").write_text("")
    (folder / "tallyx" / "agent.py").write_text(USER_AGENT)
    return folder


class Cil(ChildProcess):
    """The installed `cil` run in ``cwd``."""

    def __init__(self, *args: str, cwd: Path, env: dict[str, str] | None = None) -> None:
        super().__init__([CIL, *args], cwd, env)


def test_attach_says_which_module_it_looked_for_where_and_the_fix(tmp_path):
    user_folder(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    result = subprocess.run([CIL, "attach", "tallyx.agent:CountAgent", "--connect", "tcp/127.0.0.1:1"], cwd=elsewhere,
                            env=child_env(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.startswith(f"cil attach: no module 'tallyx' in {elsewhere} or on sys.path (from "
                                    "'tallyx.agent:CountAgent'): run from the folder that holds tallyx/"), result.stderr
    assert "--path" in result.stderr


def write_config(tmp_path: Path, body: str = "") -> Path:
    path = tmp_path / "system.toml"
    path.write_text(f"""
namespace = "att"
[zenoh]
listen = ["tcp/127.0.0.1:0"]
[rerun]
sink = "off"
{body}
[[agents]]
name = "base"
class = "tests.support.agents:EchoAgent"
""")
    return path


def test_attached_agents_stop_with_the_run_they_joined_unless_they_stay(tmp_path):
    """One launch on the port --listen names; three attached agents of the user's class (--path from
    another folder; from its own folder; --stay) and a recorder until the run finishes. The run is
    stopped: every one but the staying agent ends by itself."""
    folder, elsewhere = user_folder(tmp_path), tmp_path / "elsewhere"
    elsewhere.mkdir()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    system = CilProcess("launch", str(write_config(tmp_path)), "--out", str(tmp_path / "run"), "--listen", endpoint)
    joined: dict[str, ChildProcess] = {}
    try:
        system.wait_for(f"bus: {endpoint}  namespace: att", 60)
        system.wait_for("up: base", 60)
        common = ("--connect", endpoint, "--namespace", "att")
        joined["by-path"] = Cil("attach", "tallyx.agent:CountAgent", "--path", str(folder), "--name", "by-path",
                                *common, cwd=elsewhere)
        joined["from-folder"] = Cil("attach", "tallyx.agent:CountAgent", "--name", "from-folder", *common, cwd=folder)
        joined["stays"] = Cil("attach", "tallyx.agent:CountAgent", "--stay", "--name", "stays", *common, cwd=folder)
        joined["recorder"] = Cil("record", *common, "--out", str(tmp_path / "run.mcap"), "--until-finished",
                                 cwd=elsewhere)
        for name in ("by-path", "from-folder", "stays"):
            joined[name].wait_for(f"attached: {name} \\(tallyx.agent:CountAgent\\)", 60)
            system.wait_for(f"up: {name} \\(attached\\)", 30)
        joined["recorder"].wait_for("recording att/\\*\\* .*until the run finishes", 60)
        time.sleep(1.0)  # the recorder's durable catch-up of run/state is done

        system.signal(signal.SIGTERM)
        assert system.wait(30) == 0, system.output
        for name in ("by-path", "from-folder"):
            assert joined[name].wait(30) == 0, joined[name].output
            assert (f"stopped: {name}, as the run it joined finished (stopped by SIGTERM; run run)"
                    in joined[name].output), joined[name].output
        assert joined["recorder"].wait(30) == 0, joined["recorder"].output
        time.sleep(2.0)
        assert pid_alive(joined["stays"].proc.pid), joined["stays"].output
    finally:
        system.kill()
        for proc in joined.values():
            proc.signal(signal.SIGTERM)
        for proc in joined.values():
            proc.wait(30)
    assert joined["stays"].proc.returncode == 0, joined["stays"].output
    assert "stopped:" not in joined["stays"].output
    states = [RunState.model_validate_json(m.data) for c, m in iter_messages(tmp_path / "run.mcap")
              if c.topic == "att/run/state"]
    assert states[-1] == RunState(phase="finished", run="run", reason="stopped by SIGTERM"), states


USERS = {"launcher": "l-secret", "base": "b-secret", "watcher": "w-secret", "ops": "ops-secret"}


def test_under_security_an_attached_agent_and_a_reader_follow_the_run_state(tmp_path):
    """[security] attach names the user's class, found through `cil launch --path`; the attached
    identity and a reader identity may follow <ns>/run/state (deny by default otherwise) and stop
    with the run."""
    folder = user_folder(tmp_path)
    (tmp_path / "credentials.txt").write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    config = write_config(tmp_path, """
[security]
enabled = true
credentials = "credentials.txt"
attach = { watcher = "tallyx.agent:CountAgent" }
readers = ["ops"]
""").read_text().replace('class = "tests.support.agents:EchoAgent"',
                         'class = "tests.support.agents:EchoAgent"\nuser = "base"')
    (tmp_path / "system.toml").write_text(config)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    system = Cil("launch", str(tmp_path / "system.toml"), "--out", str(tmp_path / "run"), "--listen", endpoint,
                 "--path", str(folder), cwd=tmp_path)
    client = ("--connect", endpoint, "--namespace", "att", "--mode", "client")
    watcher = recorder = None
    try:
        system.wait_for("up: base", 60)
        watcher = Cil("attach", "tallyx.agent:CountAgent", "--user", "watcher", *client, cwd=folder,
                      env={"CIL_PASSWORD": USERS["watcher"]})
        recorder = Cil("record", *client, "--user", "ops", "--out", str(tmp_path / "ops.mcap"), "--until-finished",
                       cwd=tmp_path, env={"CIL_PASSWORD": USERS["ops"]})
        watcher.wait_for("attached: watcher", 60)
        system.wait_for(r"up: watcher \(attached\)", 30)
        recorder.wait_for("recording att/", 60)
        time.sleep(1.0)
        system.signal(signal.SIGTERM)
        assert system.wait(30) == 0, system.output
        assert watcher.wait(30) == 0, watcher.output
        assert "stopped: watcher, as the run it joined finished (stopped by SIGTERM" in watcher.output, watcher.output
        assert recorder.wait(30) == 0, recorder.output
    finally:
        system.kill()
        for proc in (watcher, recorder):
            if proc is not None:
                proc.kill()
