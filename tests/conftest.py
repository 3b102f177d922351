"""The project's own test settings, on top of cil.testing's fixtures (the installed pytest plugin).

The names below are what the project's tests have long used: ``agents`` is ``cil_agents``,
``endpoint`` is ``cil_endpoint``; ``free_port`` and ``eventually`` are cil.testing's.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

from cil.runtime.cache import CACHE_DIR_ENV
from cil.testing import Agents, eventually, free_port  # noqa: F401  (imported from here by tests)

REPO = Path(__file__).resolve().parents[1]
_OWN_CACHE = pytest.StashKey[Path]()
pytest_plugins = ["pytester", "tests.support.ros2"]  # users' suites (test_testing_kit); the ROS 2 sdk's sdk_port


def pytest_configure(config: pytest.Config) -> None:
    """The cache of derived arrays (cil.runtime.cache) starts empty for each run and is shared by
    its workers and every process they start (they inherit the variable): a run's first perception
    learns the face space, the others read it; nothing of an earlier run, or of the user's own
    cache, is read. The process that made the folder removes it at the end."""
    if CACHE_DIR_ENV not in os.environ:
        os.environ[CACHE_DIR_ENV] = tempfile.mkdtemp(prefix="cil-test-cache-")
        config.stash[_OWN_CACHE] = Path(os.environ[CACHE_DIR_ENV])


def pytest_unconfigure(config: pytest.Config) -> None:
    if (folder := config.stash.get(_OWN_CACHE, None)) is not None:
        shutil.rmtree(folder, ignore_errors=True)
        del os.environ[CACHE_DIR_ENV]


DOCS_PAGES = "tests.test_docs_commands"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """With ``-n 2 --dist loadgroup`` (README's command) a module's tests run on one worker, so
    its module-scoped fixtures (a recorded run, a trained gallery) are made once; the docs pages,
    each a reader's whole session and the longest tests, spread over both.

    The workers take the groups in the order of ``items`` (``--no-loadscope-reorder`` in
    pyproject.toml's addopts), so the long ones come first: the docs pages, then the modules with a
    ``slow`` test, then the rest, each module's tests in their own order. The quick unit tests then
    fill the end of the run on whichever worker is free. (xdist's own order, the groups with the
    most tests first, left the docs pages and the one-test integration modules for the end, where
    one worker ran them alone for the run's last minute.)"""
    for item in items:
        if item.module is not None and item.module.__name__ != DOCS_PAGES:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
    modules = list(dict.fromkeys(item.module.__name__ if item.module else "" for item in items))
    slow = {item.module.__name__ for item in items if item.module is not None and item.get_closest_marker("slow")}
    rank = {name: (0 if name == DOCS_PAGES else 1 if name in slow else 2, k) for k, name in enumerate(modules)}
    items.sort(key=lambda item: rank[item.module.__name__ if item.module else ""])


@pytest.fixture
def endpoint(cil_endpoint: str) -> str:
    return cil_endpoint


@pytest.fixture
def agents(cil_agents: Agents) -> Agents:
    return cil_agents


@pytest.fixture
def subprocess_env() -> dict[str, str]:
    """Environment for child processes: the repo importable, output unbuffered."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def cil() -> list[str]:
    """How to call the `cil` command from a test, with this interpreter."""
    return [sys.executable, "-m", "cil.runtime.cli"]
