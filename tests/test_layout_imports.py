"""The layout's rules, checked on the source (imports inside functions count too).

- No agent package imports another agent's package: each `agents/<name>/` may import the runtime,
  the shared packages, its own package and third-party libraries; replacing one agent (a real
  camera, a real third person) must never mean editing another. No agent imports the offline
  experiment (a tool that may import agents' cores, as the benchmarks do).
- The shared packages (the messages, behaviours, simulation, signals, evaluation and fleet code the
  agents share) import no agent, and nothing that does.
- No runtime module imports one that imports it back, directly or through others: the framework's
  modules form layers (an import cycle works only while every import in it happens to run late).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "agents"
#: The application's packages the agents share: agents may import them, they import no agent.
SHARED = ("messages", "behaviours", "sim", "signals", "evaluation", "fleet")
#: What an agent may import of this project besides its own package.
AGENT_MAY_IMPORT = {"runtime", *SHARED}
#: What a shared package must not import: the agents, and what imports them (tools, tests).
NOT_FOR_SHARED = {"agents", "experiment", "benchmarks", "tests"}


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


def module_name(path: Path) -> str:
    """``runtime/bag/cli.py`` -> ``cil.runtime.bag.cli`` (a package's ``__init__`` is the package)."""
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(("cil", *(parts[:-1] if parts[-1] == "__init__" else parts)))


def import_graph(folder: Path) -> dict[str, set[str]]:
    """Module -> the modules of ``folder`` it imports, anywhere in its source.

    ``from package import name`` imports the module ``package.name`` when there is one, else the
    package; importing a module also runs the ``__init__`` of each package above it.
    """
    modules = {module_name(path): path for path in folder.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        targets: set[str] = set()
        for _, imported in imported_modules(path):
            targets.add(imported)
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.ImportFrom) and not node.level and node.module:
                targets |= {f"{node.module}.{alias.name}" for alias in node.names}
        reached = set()
        for target in targets:
            parts = target.split(".")
            reached |= {".".join(parts[:k]) for k in range(1, len(parts) + 1)} & modules.keys()
        graph[name] = reached - {name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Each import cycle once, as the path from its smallest module back to it."""
    found: set[tuple[str, ...]] = set()

    def walk(path: list[str]) -> None:
        for target in sorted(graph[path[-1]]):
            if target == path[0]:
                found.add(tuple(path))
            elif target > path[0] and target not in path:
                walk(path + [target])

    for start in sorted(graph):
        walk([start])
    return [list(c) + [c[0]] for c in sorted(found)]


def test_runtime_modules_import_no_cycle() -> None:
    graph = import_graph(ROOT / "runtime")
    assert {"cil.runtime.agent", "cil.runtime.config", "cil.runtime.bus"} <= graph.keys()
    assert [" -> ".join(c) for c in cycles(graph)] == []


def test_the_cycle_check_catches_a_late_import_back() -> None:
    """The walker itself: a cycle closed by an import inside a function is found, through a
    ``from package import module`` and three modules."""
    probe = ROOT / "runtime" / "_cycle_probe_"
    probe.mkdir()
    try:
        (probe / "__init__.py").write_text("")
        (probe / "a.py").write_text("from cil.runtime._cycle_probe_ import b\n")
        (probe / "b.py").write_text("import cil.runtime._cycle_probe_.c as c\n")
        (probe / "c.py").write_text("def f():\n    from cil.runtime._cycle_probe_.a import x\n")
        found = cycles(import_graph(probe))
    finally:
        for p in probe.iterdir():
            p.unlink()
        probe.rmdir()
    assert found == [[f"cil.runtime._cycle_probe_.{m}" for m in "abca"]]


def project_imports(folder: Path) -> list[tuple[str, int, str]]:
    """(file, line, module without ``cil.``) for each import of this project under ``folder``."""
    return [(str(path.relative_to(ROOT)), line, module.removeprefix("cil."))
            for path in sorted(folder.rglob("*.py")) for line, module in imported_modules(path)
            if module.startswith("cil.")]


def violations(agent_dir: Path) -> list[str]:
    own = f"agents.{agent_dir.name}"
    bad = []
    for where, line, module in project_imports(agent_dir):
        top = module.split(".")[0]
        if top == "agents" and module != own and not module.startswith(own + "."):
            bad.append(f"{where}:{line} imports {module}")
        elif top not in AGENT_MAY_IMPORT | {"agents"}:
            bad.append(f"{where}:{line} imports {module}")
    return bad


def shared_violations(package_dir: Path) -> list[str]:
    return [f"{where}:{line} imports {module}" for where, line, module in project_imports(package_dir)
            if module.split(".")[0] in NOT_FOR_SHARED]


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


SHARED_DIRS = [ROOT / name for name in SHARED if (ROOT / name / "__init__.py").exists()]


def test_shared_packages_found() -> None:
    assert {p.name for p in SHARED_DIRS} >= {"messages", "behaviours", "sim", "signals", "evaluation"}


@pytest.mark.parametrize("package_dir", SHARED_DIRS, ids=lambda p: p.name)
def test_shared_package_imports_no_agent(package_dir: Path) -> None:
    assert shared_violations(package_dir) == []


def test_the_check_catches_an_agent_in_a_shared_package_and_the_experiment_in_an_agent() -> None:
    """The walkers themselves: a shared package importing an agent (or the experiment, which imports
    agents' cores) is caught, and so is an agent importing the experiment."""
    probe = ROOT / "evaluation" / "_layout_probe_"
    fake = ROOT / "agents" / "_layout_probe_"
    for folder in (probe, fake):
        folder.mkdir()
    try:
        (probe / "__init__.py").write_text("def f():\n    from cil.agents.memory.memory import ConceptMemory\n")
        (probe / "core.py").write_text("import cil.experiment.run\nfrom cil.messages import Keys\n")
        (fake / "__init__.py").write_text("from cil.evaluation.folds import fold_result\n")
        (fake / "agent.py").write_text("from cil.experiment.synthetic import gesture\n")
        shared, agent = shared_violations(probe), violations(fake)
    finally:
        for folder in (probe, fake):
            for p in folder.iterdir():
                p.unlink()
            folder.rmdir()
    assert [v.split(" imports ")[1] for v in shared] == ["agents.memory.memory", "experiment.run"]
    assert [v.split(" imports ")[1] for v in agent] == ["experiment.synthetic"]
