"""Every command README.md and docs/ tell a user to run (their ```sh blocks) runs, with small
parameters: fewer demonstrations and folds, a temporary --out, a free port, and the shipped
configs cut down to three actions. Commands that need a running system get one."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from cil.runtime.config_files import shipped_configs
from tests.conftest import free_port
from tests.support.doc_commands import DocCommand, doc_blocks
from tests.support.processes import ChildProcess, CilProcess
from tests.test_live_system import foreign_lines

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ACTIONS = ["strike_right", "hit_head", "heart_sign"]  # anger, unhappiness, love
#: Per flag, the small value a test uses instead of the documented one.
SMALL = {"--per-action": "2", "--folds": "2", "--demos": "40"}
#: Docs whose ```sh blocks need more than one small system on free ports (fixed router ports, a
#: fleet, certificates, a viewer): named here until this test can run them, so none is missed.
NOT_YET_RUN = {
    "docs/fleet.md": "routers on fixed ports 127.0.0.2-3:7447 and a fleet of robots",
    "docs/recording.md": "a system on tcp/127.0.0.1:7447, and `rerun FILE` opens a viewer",
    "docs/security.md": "certificates made with openssl, a secured system on a fixed port",
    "docs/results.md": "experiments over five seeds, presets and the conditions grid: tens of minutes",
    "docs/reliability.md": "the 20000-demonstration soak benchmark (its short form is a test)",
}
ALL_BLOCKS = doc_blocks()
BLOCKS = [(name, block) for name, block in ALL_BLOCKS if name.split(":")[0] not in NOT_YET_RUN]
COMMANDS = [command for _, block in BLOCKS for command in block]


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return json.dumps(value)


def small_config(name: str, out: Path, endpoint: str, *, teacher: bool = True) -> Path:
    """The shipped config ``name`` with three actions, two folds of three demonstrations, a third
    agent that reacts at once, a free port."""
    data = tomllib.loads(shipped_configs()[name].read_text(encoding="utf-8"))
    data["zenoh"]["listen"] = [endpoint]
    data.setdefault("rerun", {})["serve_port"] = free_port()
    agents = []
    for agent in data["agents"]:
        params = agent.setdefault("params", {})
        if agent["class"].endswith(":TeacherAgent"):
            if not teacher:
                continue
            params.update(per_action=2, folds=2, actions=ACTIONS)
        elif agent["class"].endswith(":PerceptionAgent"):
            params["per_expression"] = 80
        elif agent["class"].endswith(":ResponderAgent"):
            params["delay_s"] = [0, 0]  # reacts at once: a human's timing is tested in test_live_reactions
        elif agent["class"].endswith(":EvaluatorAgent"):
            params["episodes"] = 1 if params.get("episodes", 1) == 1 else 2
            agent["ends_run"] = teacher
        agents.append(agent)
    lines = [f"namespace = {_toml_value(data['namespace'])}"]
    for table, values in data.items():
        if isinstance(values, dict):
            lines += [f"[{table}]", *(f"{k} = {_toml_value(v)}" for k, v in values.items())]
    for agent in agents:
        lines += ["[[agents]]", *(f"{k} = {_toml_value(v)}" for k, v in agent.items())]
    path = out / f"{name}-small.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    """A running default system without its teacher, for the commands that join one."""
    tmp = tmp_path_factory.mktemp("system")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = CilProcess("launch", str(small_config("default", tmp, endpoint, teacher=False)), "--out", str(tmp / "run"),
                      "--rerun", "off")
    try:
        for agent in ("body", "responder", "perception", "memory"):
            proc.wait_for(f"up: {agent}", 90)
        yield endpoint
    finally:
        proc.signal(signal.SIGTERM)
        proc.wait(20)
        proc.kill()


def small_step(step: tuple[str, ...], tmp: Path, endpoint: str | None) -> list[str]:
    """The documented step with small parameters, ready to run; [] when the step is not ours to run."""
    program, *args = step
    if program in ("python", "python3") and args[:2] == ["-m", "pip"]:
        assert args[2:] in (["install", ".[test]"], ["install", "-e", ".[test]"]), step
        return []  # installing is what CI and the reader do; this test runs in the installed tree
    if program in ("python", "python3") and args[:2] == ["-m", "pytest"]:
        return []  # the suite itself
    out: list[str] = []
    it = iter(args)
    for arg in it:
        if arg in SMALL:
            out += [arg, SMALL[arg]]
            next(it)
        elif arg in ("--out", "--dataset"):  # files and folders: in this test's temporary folder
            path = tmp / next(it).strip("/")
            path.parent.mkdir(parents=True, exist_ok=True)
            out += [arg, str(path)]
        elif endpoint and "tcp/127.0.0.1:PORT" in arg:
            out.append(arg.replace("tcp/127.0.0.1:PORT", endpoint))
        elif arg.startswith("per_action="):
            out.append("per_action=1")
        else:
            out.append(arg)
    if program == "cil":
        if out[0] == "launch" and out[1] in shipped_configs():
            config = small_config(out[1], tmp, f"tcp/127.0.0.1:{free_port()}")
            run = tmp / f"run{len(list(tmp.glob('run*')))}"  # a new run folder each, as runs/<time>-<config>
            out = ["launch", str(config), *out[2:], *([] if "--out" in out else ["--out", str(run)])]
        if out[0] == "experiment" and "--per-action" not in out:
            out += ["--per-action", SMALL["--per-action"]]
        if out[0] == "attach":
            out += ["--param", f"actions={json.dumps(ACTIONS)}"]
        return [sys.executable, "-m", "cil.runtime.cli", *out]
    if program in ("python", "python3"):
        return [sys.executable, *out]
    raise AssertionError(f"no small form for {step}")


def needs_system(command: DocCommand) -> bool:
    return any("PORT" in word for step in command.steps for word in step)


def test_every_runnable_block_is_run_or_named():
    sources = {name.split(":")[0] for name, _ in ALL_BLOCKS}
    assert sources - set(NOT_YET_RUN) == {c.source.split(":")[0] for c in COMMANDS}
    assert set(NOT_YET_RUN) <= sources, "a doc named as not yet run has no sh block any more: drop it"


def test_readme_and_docs_have_runnable_commands():
    sources = {c.source.split(":")[0] for c in COMMANDS}
    assert {"README.md", "docs/sim.md", "docs/runtime.md", "docs/wire.md"} <= sources, sources
    assert any(c.line.startswith("cil launch default") for c in COMMANDS)


@pytest.fixture(scope="module")
def block_folders(tmp_path_factory) -> dict[str, Path]:
    """One folder per ```sh block: its commands run in order in it, as a reader runs them in a shell."""
    return {name: tmp_path_factory.mktemp("block") for name, _ in BLOCKS}


BLOCK_OF = {command.source: name for name, block in BLOCKS for command in block}


@pytest.mark.parametrize("command", COMMANDS, ids=[c.source for c in COMMANDS])
def test_documented_command_runs(command: DocCommand, block_folders, request):
    endpoint = request.getfixturevalue("system") if needs_system(command) else None
    for step in command.steps:
        run_step(command, step, block_folders[BLOCK_OF[command.source]], endpoint)


def run_step(command: DocCommand, step: tuple[str, ...], tmp: Path, endpoint: str | None) -> None:
    argv = small_step(step, tmp, endpoint)
    if not argv:
        return
    proc = ChildProcess(argv)
    try:
        code = proc.wait(240)
    except subprocess.TimeoutExpired:
        code = None
    finally:
        proc.kill()
    assert code == 0, f"{command}\n$ {' '.join(argv)}\n{proc.output}"
    assert not foreign_lines(proc.lines), proc.output
    if step[:2] == ("cil", "launch") and "--check" in step:
        assert proc.lines == ["ok"], proc.output
    elif step[:2] == ("cil", "launch") and "--list" not in step:
        assert proc.lines[-1] == "run completed; exit 0", proc.output
        assert any(re.match(r"report: +\S+report\.md$", line) for line in proc.lines), proc.output
        if "serve" in step:
            assert any(re.match(r"rerun: serving on 127\.0\.0\.1:\d+ until the run ends", line)
                       for line in proc.lines), proc.output
    if "--list" in step:
        assert {"default", "paper"} <= {line.split()[0] for line in proc.lines}, proc.output
    if step[:2] == ("cil", "status"):
        assert {"body", "memory", "perception", "responder"} <= {line.split()[0] for line in proc.lines}
