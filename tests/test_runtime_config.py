"""A bad config stops the launch with the file, the field, what was wrong and what is allowed."""

from __future__ import annotations

from pathlib import Path

import pytest

from cil.runtime.cli import parse_params
from cil.runtime.config import ConfigError, load_config
from tests.support.processes import run_cil

GOOD = """
namespace = "robot1"
[zenoh]
listen = ["tcp/127.0.0.1:0"]
[[agents]]
name = "echo"
class = "tests.support.agents:EchoAgent"
params = { offset = 2 }
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


def test_good_config_loads(tmp_path):
    cfg = load_config(write(tmp_path, GOOD))
    assert cfg.namespace == "robot1" and cfg.agents[0].params == {"offset": 2}


@pytest.mark.parametrize("text, expected", [
    (GOOD.replace('offset = 2', 'offset = "two"'), r"agents\[0\] \(echo\)\.params\.offset: Input should be a valid integer"),
    (GOOD.replace('offset = 2', 'ofset = 2'), r"agents\[0\] \(echo\)\.params\.ofset: Extra inputs are not permitted"),
    (GOOD.replace('[zenoh]', '[zenoh]\nmode = "mesh"'), r"zenoh\.mode: Input should be 'peer', 'client' or 'router'"),
    (GOOD.replace('tcp/127.0.0.1:0', '127.0.0.1:0'), r"zenoh\.listen: Value error, endpoint '127.0.0.1:0' needs a protocol"),
    (GOOD.replace('EchoAgent"', 'NoSuchAgent"'), r"agents\[0\] \(echo\)\.class: module 'tests.support.agents' has no class 'NoSuchAgent'"),
    (GOOD.replace('tests.support.agents', 'no.such.module'),
     r"no module 'no' (in .* or )?on sys.path \(from 'no.such.module:EchoAgent'\): run from the folder that holds no/"),
    (GOOD.replace('tests.support.agents', 'tests.support.nosuch'), r"package 'tests.support' \(.*tests/support\) has no "
     r"module 'nosuch'"),
    (GOOD.replace('class = "tests.support.agents:EchoAgent"', 'class = "EchoAgent"'), r"agents\.0\.class: String should match pattern"),
    (GOOD + GOOD[GOOD.index("[[agents]]"):], r"agent names must be unique, repeated: \['echo'\]"),
    (GOOD.replace('namespace = "robot1"', 'namespace = "a b"'), r"namespace: String should match pattern"),
    ("namespace = [", r"not valid TOML"),
    (GOOD.replace('[zenoh]', '[rerun]\nsink = "cloud"\n[zenoh]'), r"rerun\.sink: Input should be 'off', 'save', 'serve' or 'connect'"),
])
def test_bad_config_names_file_field_and_fix(tmp_path, text, expected):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=expected) as info:
        load_config(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match=r"nope.toml: cannot read config"):
        load_config(tmp_path / "nope.toml")


def test_cil_launch_reports_bad_config_and_exits_2(tmp_path):
    path = write(tmp_path, GOOD.replace('offset = 2', 'offset = "two"'))
    result = run_cil("launch", str(path))
    assert result.returncode == 2
    assert f"{path}: invalid configuration" in result.stderr and "params.offset" in result.stderr


def test_parse_params_nested_and_typed():
    assert parse_params(["a=1", "b.c=true", "d=hello", 'e=[1, 2]']) == {"a": 1, "b": {"c": True}, "d": "hello",
                                                                        "e": [1, 2]}
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        parse_params(["novalue"])
