"""`cil launch NAME` finds the configs shipped with cil from any directory; a path still works."""

from __future__ import annotations

import subprocess
import sys
import tomllib

import pytest

from cil.runtime.config import ConfigError, load_config
from cil.runtime.config_files import resolve_config, shipped_configs
from tests.support.processes import REPO, child_env


def test_shipped_configs_are_the_config_package_files():
    shipped = shipped_configs()
    assert {"default", "paper"} <= set(shipped)
    assert shipped["default"].read_bytes() == (REPO / "config" / "default.toml").read_bytes()
    assert load_config(shipped["paper"]).agents  # every shipped config is valid


def test_names_resolve_from_any_directory_and_paths_still_work(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert resolve_config("default") == shipped_configs()["default"]
    assert resolve_config("paper.toml") == shipped_configs()["paper"]
    mine = tmp_path / "default.toml"  # a file of the same name in the working directory wins
    mine.write_text('namespace = "mine"\n')
    assert resolve_config("default.toml").resolve() == mine
    assert resolve_config(str(mine)) == mine
    with pytest.raises(ConfigError, match=r"nosuch: no such config file.*shipped: .*default.*paper"):
        resolve_config("nosuch")


def test_pyproject_ships_the_config_package():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert "cil.config" in project["tool"]["setuptools"]["packages"]
    assert "*.toml" in project["tool"]["setuptools"]["package-data"]["*"]


def test_launch_list_names_the_shipped_configs_outside_the_checkout(tmp_path):
    result = subprocess.run([sys.executable, "-m", "cil.runtime.cli", "launch", "--list"], cwd=tmp_path,
                            env=child_env(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    names = [line.split()[0] for line in result.stdout.splitlines()]
    assert {"default", "paper"} <= set(names)
    assert "One fold of the paper's protocol, live" in result.stdout


def test_shipped_secure_config_loads_with_the_documented_credentials_file(tmp_path, monkeypatch):
    """docs/security.md's command makes ~/.config/cil/credentials.txt; secure.toml then validates."""
    command = next(line for line in (REPO / "docs" / "security.md").read_text().splitlines()
                   if line.startswith("mkdir -p ~/.config/cil"))
    subprocess.run(["bash", "-c", command], env={**child_env(), "HOME": str(tmp_path)}, check=True, timeout=60)
    credentials = tmp_path / ".config" / "cil" / "credentials.txt"
    assert credentials.stat().st_mode & 0o077 == 0  # readable by its owner only
    monkeypatch.setenv("HOME", str(tmp_path))
    cfg = load_config(resolve_config("secure"))
    assert cfg.security.enabled and cfg.security.credentials == credentials
    assert cfg.security.launcher_user == "launcher"
    assert {spec.user for spec in cfg.agents} == {spec.name for spec in cfg.agents}
    with pytest.raises(ConfigError, match="launcher_user 'launcher' is not in"):
        credentials.write_text("".join(line + "\n" for line in credentials.read_text().splitlines()
                                       if not line.startswith("launcher:")))
        load_config(resolve_config("secure"))


def test_set_enters_the_agents_array_by_name_and_names_a_key_that_leads_nowhere():
    config = shipped_configs()["default"]
    body = {a.name: a for a in load_config(config, {"agents.body.params.rate_hz": 40.0}).agents}["body"]
    assert body.params["rate_hz"] == 40.0 and body.params["time_scale"] == 0.0
    with pytest.raises(ConfigError, match=r"no entry named 'bodyx' at agents.bodyx; names: \[.*'body'"):
        load_config(config, {"agents.bodyx.params.rerun": False})
    with pytest.raises(ConfigError, match=r"--set zenoh.mode.x: zenoh.mode is a value, not a table"):
        load_config(config, {"zenoh.mode.x": 1})
