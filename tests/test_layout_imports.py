"""The layout's rule, checked on the source: no agent package imports another agent's package.

Each `agents/<name>/` may import `runtime`, `sim`, `behaviours`, `signals`, its own package and
third-party libraries; replacing one agent (a real camera, a real third person) must never mean
editing another. Imports inside functions count too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "agents"
#: Top-level packages of this project an agent may import besides its own.
SHARED = {"runtime", "sim", "behaviours", "signals", "experiment"}
PROJECT = SHARED | {"agents", "benchmarks", "tests"}


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """Every absolute module name a file imports, with its line (relative imports resolved)."""
    package = ".".join(("cil", *path.relative_to(ROOT).with_suffix("").parts[:-1]))
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.append((node.lineno, module))
    return found


def violations(agent_dir: Path) -> list[str]:
    own = f"agents.{agent_dir.name}"
    bad = []
    for path in sorted(agent_dir.rglob("*.py")):
        for line, module in imported_modules(path):
            if not module.startswith("cil."):
                continue
            module = module.removeprefix("cil.")
            top = module.split(".")[0]
            if top == "agents" and module != own and not module.startswith(own + "."):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
            elif top in PROJECT - SHARED - {"agents"}:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
    return bad


AGENT_DIRS = sorted(p for p in AGENTS.iterdir() if (p / "__init__.py").exists())


def test_agent_packages_found() -> None:
    assert {p.name for p in AGENT_DIRS} >= {"body", "evaluator", "memory", "perception", "responder", "teacher"}


@pytest.mark.parametrize("agent_dir", AGENT_DIRS, ids=lambda p: p.name)
def test_agent_imports_no_other_agent(agent_dir: Path) -> None:
    assert violations(agent_dir) == []


def test_the_check_catches_a_cross_import(tmp_path: Path) -> None:
    """The walker itself: an absolute, a relative and a lazy import into another agent are caught."""
    fake = ROOT / "agents" / "_layout_probe_"
    fake.mkdir()
    try:
        (fake / "__init__.py").write_text("")
        (fake / "core.py").write_text(
            "import cil.agents._layout_probe_.x\nfrom ..memory import ConceptMemory\n"
            "def f():\n    from cil.agents.body import agent\n")
        found = violations(fake)
    finally:
        for p in fake.iterdir():
            p.unlink()
        fake.rmdir()
    assert [v.split(" imports ")[1] for v in found] == ["agents.memory", "agents.body"]
