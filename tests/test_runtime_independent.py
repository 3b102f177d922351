"""The framework knows nothing of the paper: no module of runtime/ imports the application or names
one of its keys. Checked on the source: imports anywhere in a module (inside functions too),
module paths given as strings (importlib), and every string constant (docstrings and f-string
parts included) against the key suffixes the application's ``Keys`` declare."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from cil.messages import Keys
from cil.runtime.schemas import Service, Topic

ROOT = Path(__file__).resolve().parents[1]
RUNTIME = ROOT / "runtime"
#: The application's packages (cil.<name>): what runtime/ must not depend on.
APPLICATION = ("messages", "agents", "behaviours", "sim", "signals", "experiment", "config", "evaluation", "fleet")
_APP_MODULE = re.compile(r"^cil\.(" + "|".join(APPLICATION) + r")(\.[\w.]+)?(:\w+)?$")
#: every key suffix the application declares, e.g. body/joint_states
SUFFIXES = sorted({v.suffix for v in vars(Keys).values() if isinstance(v, Topic | Service)})


def _imports(tree: ast.AST) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:  # runtime's relative imports stay inside it
            found.append((node.lineno, node.module or ""))
    return found


def _strings(tree: ast.AST) -> list[tuple[int, str]]:
    return [(node.lineno, node.value) for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str)]


def violations(path: Path) -> list[str]:
    """What in one module depends on the application: its imports and strings, with their lines."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    where = path.relative_to(ROOT)
    bad = [f"{where}:{line} imports {module}" for line, module in _imports(tree) if _APP_MODULE.match(module)]
    for line, text in _strings(tree):
        if _APP_MODULE.match(text.strip()):
            bad.append(f"{where}:{line} names the module {text.strip()!r}")
        for suffix in SUFFIXES:
            if re.search(rf"(?<![\w-]){re.escape(suffix)}(?![\w-])", text):
                bad.append(f"{where}:{line} names the application's key {suffix!r}")
    return sorted(bad, key=lambda v: int(v.split(":")[1].split()[0]))


MODULES = sorted(RUNTIME.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES,
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_runtime_module_knows_nothing_of_the_application(path: Path):
    assert violations(path) == []


def test_the_check_catches_imports_module_strings_and_keys(tmp_path: Path):
    probe = RUNTIME / "_independence_probe_.py"
    probe.write_text('"""Reads body/joint_states."""\nimport cil.sim.faces\n'
                     'def f():\n    from cil.messages import Keys\n'
                     '    return importlib.import_module("cil.agents.body")\n'
                     'KEY = f"{ns}/memory/scores"\n'
                     'OK = "memory/scores_x cil.runtime.bus body/joint_statesx cil.messages_x"\n')
    try:
        found = violations(probe)
    finally:
        probe.unlink()
    assert [v.split(" ", 1)[1] for v in found] == [
        "names the application's key 'body/joint_states'", "imports cil.sim.faces", "imports cil.messages",
        "names the module 'cil.agents.body'", "names the application's key 'memory/scores'"]
    assert SUFFIXES and "memory/learn" in SUFFIXES
