"""cil installs one import package, ``cil``, whatever folders the repository keeps.

The repository's top-level folders (``runtime/``, ``agents/``, ...) are mapped to ``cil.runtime``,
``cil.agents``, ... by setuptools' ``package-dir``; with that mapping the packages must be listed
by hand, so a folder left out of the list would silently be missing from a wheel. These tests
hold the list to the folders, build the wheel and read what it holds, and refuse any import of
the old top-level names.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]
#: cil.<name> -> folder, as pyproject maps them
FOLDERS = {package: REPO / folder for package, folder in SETUPTOOLS["package-dir"].items()}
#: what cil installed before issue 20 (and what a user's code would still be tempted to import)
OLD_TOP_LEVEL = {package.removeprefix("cil.") for package in FOLDERS}
#: where this repository's Python code lives
CODE = [*FOLDERS.values(), REPO / "tests", REPO / "benchmarks", REPO / "examples"]


def package_folders() -> set[str]:
    """Every package under a mapped folder (a folder with an ``__init__.py``), as its cil. name."""
    found = set()
    for package, folder in FOLDERS.items():
        for init in folder.rglob("__init__.py"):
            relative = init.parent.relative_to(folder).parts
            found.add(".".join((package, *relative)))
    return found


def test_every_package_folder_is_listed() -> None:
    listed = set(SETUPTOOLS["packages"])
    assert package_folders() - listed == set(), "add these to [tool.setuptools] packages in pyproject.toml"
    assert listed - package_folders() == set(), "these listed packages have no folder with an __init__.py"


def test_every_listed_package_is_under_cil() -> None:
    assert all(p == "cil" or p.startswith("cil.") for p in SETUPTOOLS["packages"])
    assert all(p.startswith("cil.") for p in SETUPTOOLS["package-dir"])


def _imports(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module))
    return out


def old_imports(paths: list[Path]) -> list[str]:
    """``file:line imports X`` for every import of a pre-cil top-level name in ``paths``."""
    bad = []
    for root in paths:
        for path in sorted(root.rglob("*.py")) if root.is_dir() else [root]:
            for line, module in _imports(path):
                if module.split(".")[0] in OLD_TOP_LEVEL:
                    bad.append(f"{path.relative_to(REPO)}:{line} imports {module}")
    return bad


def test_nothing_imports_the_old_top_level_names() -> None:
    assert old_imports([p for p in CODE if p.exists()]) == []


def test_the_old_name_check_catches_one(tmp_path: Path) -> None:
    probe = REPO / "tests" / "_old_import_probe_.py"
    probe.write_text("import sim.nao\nfrom runtime.bus import Bus\nfrom cil.runtime import bus\n")
    try:
        found = old_imports([probe])
    finally:
        probe.unlink()
    assert [f.split(" imports ")[1] for f in found] == ["sim.nao", "runtime.bus"]


@pytest.mark.slow
def test_the_wheel_holds_one_top_level_package(tmp_path: Path) -> None:
    """Build the wheel as pip would and read its file list: only ``cil/`` and its metadata.

    From a copy of the checkout: setuptools builds in the source tree (``build/``).
    """
    source = tmp_path / "source"
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(".git", ".venv", "build", "*.egg-info", "runs",
                                                                  "__pycache__", ".pytest_cache", "*.so"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(tmp_path), str(source)],
                   check=True, capture_output=True, timeout=300)
    wheel, = tmp_path.glob("*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {name.split("/")[0] for name in names if not name.split("/")[0].endswith((".dist-info", ".data"))}
    assert tops == {"cil"}, sorted(tops)
    assert not any(name.startswith("cil/tests/") or "/tests/" in name for name in names)
    # the package data travels with it: shipped configs, the URDF
    assert "cil/config/default.toml" in names and "cil/sim/nao.urdf" in names
    # and the memory's kernels, compiled by the build (pyproject.toml's ext-modules)
    for kernel in ("_forward_kernel", "_scaling_kernel"):
        assert any(n.startswith(f"cil/agents/memory/{kernel}.") and n.endswith(".so") for n in names), kernel
