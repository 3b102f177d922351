"""Commands and configs come from the packages that ship them (entry points `cil.commands` and
`cil.configs`), as installed: a plugin that fails to load or to register takes only its own command
down and says which entry point failed and how; a package's configs are found by name, and one
name shipped twice is told apart by its entry point."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import tomllib
from pathlib import Path

from tests.support.processes import REPO, child_env

PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))


def installed(folder: Path, name: str, entry_points: str, modules: dict[str, str]) -> Path:
    """A distribution ``name`` in ``folder`` as pip leaves one (``*.dist-info`` with its entry points),
    with ``modules`` (relative path -> source) beside it; put ``folder`` on PYTHONPATH to install it."""
    info = folder / f"{name}-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(entry_points)
    for relative, source in modules.items():
        (folder / relative).parent.mkdir(parents=True, exist_ok=True)
        (folder / relative).write_text(source)
    return folder


def cil_with(folder: Path, *args: str) -> subprocess.CompletedProcess:
    env = child_env()
    env["PYTHONPATH"] = os.pathsep.join([str(folder), env["PYTHONPATH"]])
    return subprocess.run([sys.executable, "-m", "cil.runtime.cli", *args], cwd=folder, env=env,
                          capture_output=True, text=True, timeout=60)


PLUGINS = """\
[cil.commands]
hello = cil_test_plugins.good:register
nomodule = cil_test_plugins.gone:register
halfway = cil_test_plugins.halfway:register
"""
GOOD = """\
def register(sub):
    p = sub.add_parser("hello", help="says hello")
    p.add_argument("--who", default="world")
    p.set_defaults(run=lambda args: print(f"hello {args.who}"))
"""
HALFWAY = """\
def register(sub):
    sub.add_parser("halfway", help="fails after adding its parser")
    raise RuntimeError("the plugin's own bug")
"""


def test_a_broken_plugin_takes_only_its_own_command_down(tmp_path):
    folder = installed(tmp_path, "cil-test-plugins", PLUGINS, {
        "cil_test_plugins/__init__.py": "", "cil_test_plugins/good.py": GOOD, "cil_test_plugins/halfway.py": HALFWAY})
    listing = cil_with(folder, "--help")
    assert listing.returncode == 0, listing.stderr
    for command in ("launch", "bag", "transfer", "hello", "nomodule", "halfway"):
        assert f"    {command} " in listing.stdout or f"    {command}\n" in listing.stdout, (command, listing.stdout)
    assert "not available: its plugin failed to load" in listing.stdout

    hello = cil_with(folder, "hello", "--who", "plugins")
    assert (hello.returncode, hello.stdout) == (0, "hello plugins\n"), hello.stderr
    others = cil_with(folder, "launch", "--list")
    assert others.returncode == 0 and "default" in others.stdout, others.stderr

    gone = cil_with(folder, "nomodule", "--any", "args")
    assert gone.returncode == 2 and "Traceback" not in gone.stderr
    assert gone.stderr.startswith("cil nomodule: entry point nomodule = 'cil_test_plugins.gone:register' (group "
                                  "cil.commands, from cil-test-plugins) failed: ModuleNotFoundError: No module named "
                                  "'cil_test_plugins.gone'; reinstall cil-test-plugins"), gone.stderr
    half = cil_with(folder, "halfway")
    assert half.returncode == 2 and "failed: RuntimeError: the plugin's own bug" in half.stderr, half.stderr


CONFIG = '# A config of my own: one agent.\nnamespace = "mine"\n'


def test_configs_of_an_installed_package_are_found_by_name_and_a_shared_name_by_its_package(tmp_path):
    folder = installed(tmp_path, "cil-test-configs", "[cil.configs]\nmine = cil_test_configs\n", {
        "cil_test_configs/__init__.py": "", "cil_test_configs/solo.toml": CONFIG,
        "cil_test_configs/default.toml": CONFIG})
    listing = cil_with(folder, "launch", "--list")
    assert listing.returncode == 0, listing.stderr
    names = {line.split()[0]: line for line in listing.stdout.splitlines()}
    assert "solo" in names and "A config of my own" in names["solo"]
    assert {"paper", "cil:default", "mine:default"} <= set(names) and "default" not in names
    ambiguous = cil_with(folder, "launch", "default")
    assert ambiguous.returncode == 2, ambiguous.stderr
    assert "several installed packages ship a config of that name: say which, cil:default or mine:default" \
        in ambiguous.stderr


def test_the_packages_own_commands_and_configs_are_entry_points():
    commands = PYPROJECT["project"]["entry-points"]["cil.commands"]
    assert {"record", "replay", "bag", "experiment", "record-demos", "transfer"} <= set(commands)
    assert commands["transfer"] == "cil.fleet.transfer:register"
    assert PYPROJECT["project"]["entry-points"]["cil.configs"] == {"cil": "cil.config"}
    imported = {node.module for node in ast.walk(ast.parse((REPO / "runtime" / "cli.py").read_text()))
                if isinstance(node, ast.ImportFrom) and node.module}
    assert all(module.startswith("cil.runtime") or not module.startswith("cil") for module in imported), imported


def test_registering_every_command_loads_no_message_schema_nor_numpy():
    """Every `cil` command pays for what registering the others imports: the commands' messages and
    numpy load when a command runs (`cil --help` took 0.9 s with them, 0.5 s without)."""
    probe = ("import sys\nfrom cil.runtime.cli import build_parser\nbuild_parser()\n"
             "print(sorted(m for m in sys.modules if m == 'numpy' or m.startswith('cil.messages')))")
    done = subprocess.run([sys.executable, "-c", probe], cwd=REPO, env=child_env(), capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]", done.stdout
