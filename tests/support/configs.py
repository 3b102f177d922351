"""A shipped or written config, cut down so that a test runs it in seconds: a few actions, two folds
of two demonstrations, third agents that react at once, the bus on a given endpoint."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Literal

from cil.runtime.config_files import shipped_configs
from cil.testing import free_port

ACTIONS = ["strike_right", "hit_head", "heart_sign"]  # anger, unhappiness, love
#: one action per concept: a config whose teachers teach concepts by name (the fleet) needs them all
EVERY_CONCEPT = ["strike_right", "hit_head", "fist_up_down", "heart_sign", "cut_through"]
PER_ACTION, FOLDS = 2, 2

#: keep the teachers; drop them (the run lasts until a signal); or have them hold before the test phase
#: (``hold_before_test``: the run lasts until each is resumed on ``teacher/resume``)
Teachers = Literal["keep", "drop", "hold"]


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return json.dumps(value)


def small_config(source: str | Path, out: Path, listen: list[str], *, teachers: Teachers = "keep") -> Path:
    """``source`` (a shipped config's name, or a TOML file) made small, written to ``out`` (a folder
    for a shipped config, else beside ``source``, so that its relative paths still hold) and returned."""
    shipped = isinstance(source, str) and source in shipped_configs()
    path = shipped_configs()[source] if shipped else Path(source)
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    data.setdefault("zenoh", {})["listen"] = listen
    data.setdefault("rerun", {})["serve_port"] = free_port()
    taught = any("teach" in a.get("params", {}) for a in data["agents"] if a["class"].endswith(":TeacherAgent"))
    agents = []
    for agent in data["agents"]:
        params = agent.setdefault("params", {})
        if agent["class"].endswith(":TeacherAgent"):
            if teachers == "drop":
                continue
            params.update(per_action=PER_ACTION, folds=FOLDS, actions=EVERY_CONCEPT if taught else ACTIONS)
            if teachers == "hold":
                params["hold_before_test"] = True
        elif agent["class"].endswith(":PerceptionAgent"):
            params["per_expression"] = 80
        elif agent["class"].endswith(":ResponderAgent"):
            params["delay_s"] = [0, 0]  # reacts at once: a human's timing is tested in test_live_reactions
        elif agent["class"].endswith(":EvaluatorAgent"):
            params["episodes"] = 1 if params.get("episodes", 1) == 1 else FOLDS
            agent["ends_run"] = teachers != "drop"
        agents.append(agent)
    lines = [f"namespace = {_toml_value(data.get('namespace', 'cil'))}"]
    for table, values in data.items():
        if isinstance(values, dict):
            lines += [f"[{table}]", *(f"{k} = {_toml_value(v)}" for k, v in values.items())]
    for agent in agents:
        lines += ["[[agents]]", *(f"{k} = {_toml_value(v)}" for k, v in agent.items())]
    target = (out if shipped else path.parent) / f"{path.stem}-small.toml"
    target.write_text("\n".join(lines) + "\n")
    return target
