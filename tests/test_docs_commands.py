"""Every page of README.md and docs/ runs as a reader runs it: its ```sh commands in order, in one
empty folder (a HOME of its own), with the files it says to save written there.

Small parameters: fewer demonstrations, folds and seeds, the shipped configs (and the configs a
page writes) cut to a few actions, free ports instead of the pages' fixed ones. A command a reader
leaves running in a shell of its own (a system others join, a router, an attached agent, a
recorder) runs in the background until the page's end: then a system without ``--stay`` is
stopped (SIGTERM; its teachers were left out, so it runs until then), what joined it must end
with it, and the rest gets Ctrl-C; each must exit 0. Commands naming ``tcp/127.0.0.1:PORT`` join
one shared system. Installing, the project's own suite and opening a viewer are not run here.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from cil.runtime.config_files import shipped_configs
from cil.testing import free_port
from tests.support.configs import small_config
from tests.support.doc_commands import REPO, DocCommand, DocFile, doc_pages, split_steps
from tests.support.processes import STARTUP_S, ChildProcess, CilProcess
from tests.test_live_system import foreign_lines

pytestmark = [pytest.mark.integration, pytest.mark.slow]

PAGES = doc_pages()
#: Per flag, the small value a test uses instead of the documented one.
SMALL = {"--per-action": "2", "--folds": "2", "--demos": "40", "--frames": "60"}
SHARED = "tcp/127.0.0.1:PORT"  # the port a launcher printed: commands with it join the shared system
FIXED = re.compile(r"\b(tcp|tls)/(127\.0\.0\.\d+):(\d{4,5})\b")  # a page's fixed endpoints
#: programs run step by step with small parameters; any other line runs in bash as written
PROGRAMS = {"cil", "python", "python3", "pytest", "rerun", "cd"}
TIMEOUT_S = 240


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    """A running default system without its teacher, for the commands that join one."""
    tmp = tmp_path_factory.mktemp("system")
    endpoint = f"tcp/127.0.0.1:{free_port('127.0.0.1')}"
    proc = CilProcess("launch", str(small_config("default", tmp, [endpoint], teachers="drop")), "--out",
                      str(tmp / "run"), "--rerun", "off")
    try:
        for agent in ("body", "responder", "perception", "memory"):
            proc.wait_for(f"up: {agent}", STARTUP_S)
        yield endpoint
    finally:
        proc.signal(signal.SIGTERM)
        proc.wait(20)
        proc.kill()


def is_shell(line: str) -> bool:
    """A line only a shell runs: pipes, redirections, subshells, variables, or a program of its own."""
    lexer = shlex.shlex(line, posix=True, punctuation_chars=True)
    lexer.whitespace_split = True
    tokens = list(lexer)
    if any(set(t) <= set("();<>|&") and t != "&&" for t in tokens) or "$" in line:
        return True
    return any(step[0] not in PROGRAMS for step in split_steps(line))


def cil_words(line: str) -> list[str]:
    """The words of the line's `cil` command (`cil` itself left out), [] when it has none."""
    words = shlex.split(line, comments=True)
    return words[words.index("cil") + 1:] if "cil" in words else []


def addresses(endpoints) -> set[str]:
    """Where endpoints listen, whatever their protocol (a TLS and a plain port are one port)."""
    return {endpoint.partition("/")[2] for endpoint in endpoints}


def config_at(words: list[str]) -> int | None:
    """Where the config is in the words of `cil launch ...`, None for another command or none."""
    if words[:1] != ["launch"]:
        return None
    k = 1
    while k < len(words):
        if words[k] in ("--out", "--rerun", "--processes", "--listen", "--path", "--set"):
            k += 2
        elif words[k].startswith("-"):
            k += 1
        else:
            return k
    return None


def option(words: list[str] | tuple[str, ...], flag: str) -> list[str]:
    return [words[i + 1] for i, w in enumerate(words[:-1]) if w == flag]


@dataclass
class Background:
    """A command left running in a shell of its own."""

    command: DocCommand
    kind: str  # launch, router, attach, record
    proc: ChildProcess
    words: list[str]
    listens: list[str]
    stay: bool = False

    @property
    def ends_with_run(self) -> bool:
        return self.kind == "attach" or (self.kind == "record" and "--until-finished" in self.words)

    def wait(self, timeout: float, sig: int | None = None) -> None:
        if sig is not None and self.proc.proc.poll() is None:
            self.proc.signal(sig)
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            code = None
        assert code == 0, f"{self.command} (left running) ended with {code}:\n{self.proc.output}"
        assert not foreign_lines(self.proc.lines), self.proc.output


class PageRun:
    """One page run as a reader runs it: one folder, its own HOME, the page's endpoints on free ports."""

    def __init__(self, name: str, folder: Path, shared: Callable[[], str]) -> None:
        self.name, self.cwd, self.shared = name, folder, shared
        self.home = folder / ".home"
        self.home.mkdir()
        self.ports: dict[tuple[str, str], str] = {}
        self.background: list[Background] = []
        #: what each command did: printed at the end of the page (pytest -s, or when it fails)
        self.log: list[str] = []
        events = PAGES[name]
        self.joined = {ep for e in events if isinstance(e, DocCommand) for ep in option(
            cil_words(self.endpoints(e.line)), "--connect")}

    def endpoints(self, text: str) -> str:
        """``text`` with the page's fixed endpoints on this run's free ports (the same one each time)."""
        def free(match: re.Match) -> str:
            proto, host, port = match.groups()
            new = self.ports.setdefault((host, port), str(free_port(host)))
            return f"{proto}/{host}:{new}"

        return FIXED.sub(free, text)

    def env(self) -> dict[str, str]:
        return {"HOME": str(self.home), "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}

    def do(self, event: DocCommand | DocFile) -> None:
        if isinstance(event, DocFile):
            path = self.cwd / event.path
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(self.endpoints(event.text), encoding="utf-8")
            return
        shared = SHARED in event.line
        line = self.endpoints(event.line).replace(SHARED, self.shared() if shared else SHARED)
        self.finish_writers_of(line)
        if is_shell(line):
            self.run_shell(event, line, shared)
            return
        for step in split_steps(line):
            if step[0] == "cd":
                self.cwd = (self.cwd / Path(step[1]).expanduser()).resolve()
                continue
            argv = self.small_step(step)
            if argv:
                self.run(event, argv, list(step[1:]) if step[0] == "cil" else [], shared)

    def run_shell(self, command: DocCommand, line: str, shared: bool) -> None:
        """A line in bash, as written; the folder it ends in is the page's from then on."""
        words = cil_words(line)
        if self.kind(words, shared) is not None:
            self.run(command, ["bash", "-c", line], words, shared)
            return
        here = self.cwd / ".cwd"
        self.run(command, ["bash", "-c", f'{line}\nstatus=$?\npwd > "{here}"\nexit $status'], words, shared)
        self.cwd = Path(here.read_text().strip())

    # ---------------------------------------------------------------- small parameters
    def small_step(self, step: tuple[str, ...]) -> list[str]:
        """The documented step with small parameters, ready to run; [] when it is not this test's to run."""
        program, *args = step
        if program in ("python", "python3") and args[:2] == ["-m", "pip"]:
            return []  # installing is what CI and the reader do; this test runs in the installed tree
        if program in ("python", "python3") and args[:2] == ["-m", "pytest"] and self.name == "README.md":
            return []  # the project's own suite: .ci/run runs it
        if program == "rerun" and len(args) == 1:
            return []  # opens the viewer
        out: list[str] = []
        it = iter(args)
        for arg in it:
            if arg in SMALL:
                out += [arg, SMALL[arg]]
                next(it)
            elif arg == "--seeds":
                out += [arg, next(it)]  # the first seed only
                for rest in it:
                    if rest.startswith("-"):
                        out.append(rest)
                        break
            elif arg.startswith("per_action="):
                out.append("per_action=1")
            elif arg == "--out" and program != "cil":  # a checkout's file (sim/nao.urdf), made here
                path = next(it)
                (self.cwd / path).parent.mkdir(parents=True, exist_ok=True)
                out += [arg, path]
            else:
                out.append(arg)
        if program in ("python", "python3"):
            if out and out[0].endswith(".py") and not (self.cwd / out[0]).exists():
                out[0] = str(REPO / out[0])  # a script of the checkout (benchmarks/)
            return [sys.executable, *out]
        if program == "pytest":
            return [sys.executable, "-m", "pytest", *out]
        if program == "rerun":
            return [str(Path(sys.executable).parent / "rerun"), *out]
        if (at := config_at(out)) is not None:
            teachers = "keep" if "--stay" in out or not self.joins(self.listens(out)) else "drop"
            config = out[at] if out[at] in shipped_configs() else self.cwd / out[at]
            out[at] = str(small_config(config, self.cwd, self.listens(out), teachers=teachers))
            out = [w for i, w in enumerate(out) if not (w == "--listen" or (i and out[i - 1] == "--listen"))]
        if out[0] in ("experiment", "record-demos") and "--per-action" not in out:
            out += ["--per-action", SMALL["--per-action"]]
        if out[0] == "experiment" and "--folds" not in out:
            out += ["--folds", SMALL["--folds"]]
        if out[0] == "attach" and any(w.endswith(":TeacherAgent") for w in out):
            out += ["--param", 'actions=["strike_right", "hit_head", "heart_sign"]']
        return [sys.executable, "-m", "cil.runtime.cli", *out]

    def listens(self, words: list[str]) -> list[str]:
        """Where `cil launch WORDS` puts its bus: --listen, else its config's [zenoh] listen."""
        if option(words, "--listen"):
            return option(words, "--listen")
        config = words[config_at(words)]
        if config in shipped_configs():
            return ["tcp/127.0.0.1:0"]
        data = tomllib.loads((self.cwd / config).read_text(encoding="utf-8"))
        return data.get("zenoh", {}).get("listen", ["tcp/127.0.0.1:0"])

    def joins(self, endpoints: list[str]) -> bool:
        return bool(set(endpoints) & self.joined)

    # ---------------------------------------------------------------- running
    def kind(self, words: list[str], shared: bool) -> str | None:
        """What a `cil` command left running in a shell of its own is, or None if it runs to its end
        (``shared``: it joins the shared system, which outlives the page)."""
        if not words:
            return None
        if config_at(words) is not None and ("--stay" in words or self.joins(self.listens(words))):
            return "launch"
        if words[0] == "router" or words[0] == "record":
            return words[0]
        if words[0] == "attach" and not shared:
            return "attach"
        return None

    def run(self, command: DocCommand, argv: list[str], words: list[str], shared: bool) -> None:
        kind = self.kind(words, shared)
        if config_at(words) is not None and "--check" not in words:
            self.end_runs(set(self.listens(words)))  # the page has its reader stop a system on that port first
        started = time.monotonic()
        proc = ChildProcess(argv, cwd=self.cwd, env=self.env(), new_session=kind is not None)
        if kind is not None:
            self.background.append(Background(command, kind, proc, words,
                                              self.listens(words) if kind == "launch" else option(words, "--listen"),
                                              stay="--stay" in words))
            self.wait_ready(self.background[-1], argv)
            self.log.append(f"{command.source}: left running ({kind}), ready in {time.monotonic() - started:.0f} s")
            return
        try:
            code = proc.wait(TIMEOUT_S)
        except subprocess.TimeoutExpired:
            code = None
        finally:
            proc.kill()
        self.log.append(f"{command.source}: exit {code} in {time.monotonic() - started:.0f} s"
                        + (f": {proc.lines[-1][:150]}" if proc.lines else ""))
        assert code == 0, f"{command}\n$ {shlex.join(argv)}\n{proc.output}"
        assert not foreign_lines(proc.lines), proc.output
        check_output(words, proc.lines, proc.output)

    def wait_ready(self, bg: Background, argv: list[str]) -> None:
        if bg.kind == "launch":
            words = argv[argv.index("launch"):]
            config = tomllib.loads(Path(words[config_at(words)]).read_text(encoding="utf-8"))
            bg.proc.wait_for(r"^up: \S+ \(pid \d+\)", STARTUP_S, count=len(config["agents"]))
            if bg.stay:
                bg.proc.wait_for("its agents stay up until Ctrl-C", TIMEOUT_S)
        else:
            bg.proc.wait_for({"router": "^router listening", "attach": "^attached: ", "record": "^recording "}[bg.kind],
                             STARTUP_S)

    def finish_writers_of(self, line: str) -> None:
        """A command that reads what a recorder left running writes waits until it has finished."""
        names = {(self.cwd / word).resolve() for word in shlex.split(line, comments=True)}
        for bg in list(self.background):
            if bg.kind == "record" and (self.cwd / option(bg.words, "--out")[0]).resolve() in names:
                if bg.ends_with_run:  # the reader waits for the run it records to end
                    self.end_runs(option(bg.words, "--connect"))
                if bg in self.background:
                    self.end(bg, signal.SIGINT)

    def end_runs(self, on: set[str] | list[str] | None = None) -> None:
        """Stop the systems running without --stay (they were launched without teachers), those
        listening ``on`` these endpoints only if given, and wait for what joined them to end with them."""
        ending = [b for b in self.background if b.kind == "launch" and not b.stay
                  and (on is None or addresses(on) & addresses(b.listens))]
        launched = {ep for b in ending for ep in b.listens}
        for bg in ending:
            self.end(bg, signal.SIGTERM)
        for bg in [b for b in self.background if b.ends_with_run and set(option(b.words, "--connect")) & launched]:
            self.end(bg)

    def end(self, bg: Background, sig: int | None = None) -> None:
        self.background.remove(bg)
        bg.wait(90, sig)
        how = f"on {signal.Signals(sig).name}" if sig else "by itself"
        self.log.append(f"{bg.command.source}: ended {how}, exit 0")

    def close(self) -> None:
        """The page's end: its runs end, then what is left gets Ctrl-C, the last started first."""
        self.end_runs()
        while self.background:
            self.end(self.background[-1], signal.SIGINT)

    def kill(self) -> None:
        for bg in self.background:
            bg.proc.kill()


def check_output(words: list[str], lines: list[str], output: str) -> None:
    """What a command must have printed beyond its exit status."""
    if words[:1] == ["launch"] and "--check" in words:
        assert lines == ["ok"], output
    elif words[:1] == ["launch"] and "--list" not in words:
        assert lines[-1] == "run completed; exit 0", output
        assert any(re.match(r"(report|results): +\S+\.(md|json)$", line) for line in lines), output
        if "serve" in words:
            assert any(re.match(r"rerun: serving on 127\.0\.0\.1:\d+ until the run ends", line)
                       for line in lines), output
    if "--list" in words:
        assert {"default", "paper"} <= {line.split()[0] for line in lines}, output
    if words[:1] in (["echo"], ["call"]):  # one JSON per line (echo: maybe none); notes are `cil ...: ` lines
        replies = [json.loads(line) for line in lines if not line.startswith("cil ")]
        assert replies or words[0] == "echo", output
    if words[:1] == ["status"]:
        assert {"body", "memory", "perception", "responder"} <= {line.split()[0] for line in lines}, output


def test_the_pages_with_commands_are_all_here():
    assert {"README.md", "docs/sim.md", "docs/runtime.md", "docs/wire.md", "docs/extending.md", "docs/fleet.md",
            "docs/recording.md", "docs/security.md", "docs/results.md", "docs/reliability.md"} <= set(PAGES), set(PAGES)
    assert any(e.line.startswith("cil launch default") for e in PAGES["README.md"] if isinstance(e, DocCommand))


def test_ci_runs_the_readmes_test_command_then_the_examples_tests_in_its_folder():
    """What this test leaves to CI (README's test command) is what .ci/run runs, verbatim, and then
    the example package is installed and its tests run in its own folder."""
    (readme,) = [e for e in PAGES["README.md"] if isinstance(e, DocCommand) and "pytest" in e.line]
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert readme.line in ci, (readme.line, ci)
    after = ci[ci.index(readme.line) + 1:]
    assert after[-2:] == ["python3 -m pip install --quiet ./examples/tally", "cd examples/tally && python3 -m pytest -q"]


def test_extending_shows_the_examples_files_as_they_are():
    """docs/extending.md's files are examples/tally's, every one of them, verbatim."""
    shown = {e.path: e.text for e in PAGES["docs/extending.md"] if isinstance(e, DocFile)}
    files = subprocess.run(["git", "ls-files", "examples/tally"], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split()
    real = {str(Path(f).relative_to("examples/tally")): (REPO / f).read_text(encoding="utf-8") for f in files}
    assert set(shown) == set(real), (sorted(shown), sorted(real))
    for path, text in real.items():
        assert shown[path] == text, f"docs/extending.md's {path} differs from examples/tally/{path}"


# A page runs its commands one after another, each bounded by TIMEOUT_S: README's take 200 s on a
# quiet machine and reached the suite's default 300 s under its own load (two workers of live
# systems), where the shared system then had no time left to start for the pages after it.
@pytest.mark.timeout(900)
@pytest.mark.parametrize("page", sorted(PAGES))
def test_every_command_of_the_page_runs(page, tmp_path, request):
    run = PageRun(page, tmp_path, lambda: request.getfixturevalue("system"))
    started = time.monotonic()
    try:
        for event in PAGES[page]:
            run.do(event)
        run.close()
    finally:
        run.kill()
        print("\n".join([*run.log, f"{page}: {time.monotonic() - started:.0f} s"]))
