"""Errors before start: each agent class checks its params (the files they name, what those hold)
before any agent starts, and an agent whose setup failed ends with that error alone.

Without the checks, a lesson naming an action no gesture performs crashed the teacher at
its first lesson; three restarts later the run failed (exit 1). `cil launch --check` and every
launch now refuse it at once, naming the file, the field and the fix (exit 2). Checking a config
imports every agent class in the launcher's process, so those classes import no robot, vision or
learning library until their setup.
"""

from __future__ import annotations

import asyncio
import json
import logging
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cil.agents.responder.agent import ResponderAgent, ResponderParams
from cil.agents.teacher.agent import TeacherAgent, TeacherParams
from cil.behaviours.dataset import DEFAULT_JOINTS, DemoDataset
from cil.behaviours.lesson import DEFAULT_LESSON_PATH
from cil.runtime.agent import AgentContext, open_session, serve_agent
from cil.runtime.checks import ProblemsFound
from cil.runtime.config import ConfigError, ZenohSettings, load_config
from tests.conftest import free_port
from tests.support.agents import FailingSetupAgent
from tests.support.lessons import write_lesson
from tests.support.processes import REPO, child_env, run_cil

#: What the launcher must not load to check a config (each takes 0.3-1.5 s and tens of MB).
HEAVY = ("pybullet", "hmmlearn", "cv2", "rerun", "matplotlib", "scipy", "sklearn")

TEACHER = "cil.agents.teacher.agent:TeacherAgent"
RESPONDER = "cil.agents.responder.agent:ResponderAgent"
EVALUATOR = "cil.agents.evaluator.agent:EvaluatorAgent"
FLEET = "cil.agents.fleet.agent:FleetAgent"
ANGER = ("anger", "angry", "face", ["strike_right"])
LOVE = ("love", "love", "caress", ["heart_sign"])


table = write_lesson  # a lesson file of (name, effect, response, actions) rows, Table I's gestures and faces


def recording(path: Path, actions: list[str], joints: tuple[str, ...] = DEFAULT_JOINTS) -> Path:
    """A replay file (what `cil record-demos` writes) of one short demonstration per action."""
    DemoDataset(sequences=tuple(np.zeros((5, len(joints))) for _ in actions), action=tuple(actions),
                concept=tuple(actions), effect=tuple(actions), rate_hz=50.0, seed=0, joints=joints).save(path)
    return path


def out_of_reach(path: Path) -> Path:
    """Table I with strike_right moved 12 cm to the left: its backswing crosses the body, beyond the shoulder roll."""
    return _edited(path, "[gesture.strike_right]\ncentre = [0.13, -0.13, 0.13]", "[gesture.strike_right]\ncentre = [0.13, -0.01, 0.13]")


def bad_times(path: Path) -> Path:
    """Table I with one time for strike_right's six points."""
    return _edited(path, "times = [0.5, 0.45, 0.3, 0.2, 0.2, 0.7]", "times = [0.5]")


def _edited(path: Path, old: str, new: str) -> Path:
    text = DEFAULT_LESSON_PATH.read_text(encoding="utf-8")
    assert old in text
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


def toml(value: object) -> str:
    """A TOML value: inline tables for dicts, JSON's spelling for the rest."""
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml(v)}" for k, v in value.items()) + " }"
    if isinstance(value, list):
        return "[" + ", ".join(map(toml, value)) + "]"
    return json.dumps(value)


def config(tmp_path: Path, *agents: tuple[str, str, dict]) -> Path:
    """A config file of (name, class, params) agents."""
    path = tmp_path / "system.toml"
    path.write_text("".join(f'[[agents]]\nname = "{name}"\nclass = "{cls}"\nparams = {toml(params)}\n\n'
                            for name, cls, params in agents))
    return path


CASES = {
    "lesson names an action it gives no gesture": (
        lambda d: [("teacher", TEACHER, {"lesson": str(table(d / "t.toml", ANGER, ("love", "love", "caress",
                                                                                          ["heart_sign", "wave"])))})],
        r"agents\[0\] \(teacher\)\.params\.lesson: .*t\.toml: actions \['wave'\] have no gesture: add a "
        r"\[gesture\.<action>\] table for each",
        r"fix: correct the file, or give lesson = \"table1\" for the paper's Table I"),
    "lesson shows a face it does not define": (
        lambda d: [("responder", RESPONDER, {"lesson": str(table(d / "t.toml", ("anger", "furious", "face",
                                                                                       ["strike_right"]), LOVE))})],
        r"agents\[0\] \(responder\)\.params\.lesson: .*t\.toml: 'face' concepts show expressions \['furious'\] "
        r"that the lesson does not define: add a \[face\.<expression>\] table",
        r"fix: correct the file, or give lesson = \"table1\" for the paper's Table I"),
    "lesson gives an effect twice": (
        lambda d: [("evaluator", EVALUATOR, {"lesson": str(table(d / "t.toml", ANGER, ("rage", "angry", "face",
                                                                                       ["strike_left"])))})],
        r"agents\[0\] \(evaluator\)\.params\.lesson: .*t\.toml: concept effects \['angry'\] appear more than once",
        r"fix: correct the file"),
    "lesson gesture out of reach": (
        lambda d: [("teacher", TEACHER, {"lesson": str(out_of_reach(d / "t.toml"))})],
        r"agents\[0\] \(teacher\)\.params\.lesson: .*t\.toml: gesture\.strike_right: at its widest variation the "
        r"hand path at \d\.\d\d s is more than 25 mm from anything the arm reaches within its joint limits",
        r"fix: move its centre or points towards the arm's workspace"),
    "lesson entry of the wrong shape": (
        lambda d: [("teacher", TEACHER, {"lesson": str(bad_times(d / "t.toml"))})],
        r"agents\[0\] \(teacher\)\.params\.lesson: .*t\.toml: gesture\.strike_right: times has 1 entries and "
        r"points 6: give the time to reach each point", r"fix: correct the file"),
    "lesson missing": (
        lambda d: [("evaluator", EVALUATOR, {"lesson": str(d / "none.toml")})],
        r"agents\[0\] \(evaluator\)\.params\.lesson: .*none\.toml: cannot read the lesson", r"fix: "),
    "teacher's actions not in its table": (
        lambda d: [("teacher", TEACHER, {"lesson": "table1", "actions": ["strike_right", "wave"]})],
        r"agents\[0\] \(teacher\)\.params\.actions: actions \['wave'\] are not in the lesson",
        r"fix: name actions of the lesson: \['strike_right', 'strike_left', "),
    "teacher's concepts not in its table": (
        lambda d: [("teacher", TEACHER, {"lesson": "table1", "teach": ["anger", "envy"]})],
        r"agents\[0\] \(teacher\)\.params\.teach: concepts \['envy'\] are not in the lesson",
        r"fix: name concepts of the lesson: \['anger', 'unhappiness', "),
    "replay file of joints the body does not take": (
        lambda d: [("teacher", TEACHER, {"lesson": "table1", "source": "replay", "dataset": str(recording(
            d / "demos.npz", ["strike_right"], ("LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll")))})],
        r"agents\[0\] \(teacher\)\.params\.dataset: .*demos\.npz: the recording's joints are \['LShoulderPitch', "
        r".*\]; the body takes \['RShoulderPitch', 'RShoulderRoll', 'RElbowYaw', 'RElbowRoll'\]",
        r"fix: record one with `cil record-demos --out FILE`"),
    "replay file of actions not in the table": (
        lambda d: [("teacher", TEACHER, {"source": "replay", "lesson": str(table(d / "t.toml", ANGER, LOVE)),
                                         "dataset": str(recording(d / "demos.npz", ["strike_right", "hit_head"]))})],
        r"agents\[0\] \(teacher\)\.params\.dataset: .*demos\.npz: actions \['hit_head'\] are not in the lesson "
        r".*t\.toml", r"fix: replay a recording of the lesson's actions"),
    "fleet exchanges a concept not in its table": (
        lambda d: [("coordinator", FLEET, {"lesson": "table1", "robots": ["a", "b"], "exchange": [{"from": "a", "to": "b"}, {
            "from": "b", "to": "a", "concepts": ["anger", "envy"]}]})],
        r"agents\[0\] \(coordinator\)\.params\.exchange\.1\.concepts: concepts \['envy'\] are not in the lesson",
        r"fix: name concepts of the lesson"),
}


@pytest.mark.parametrize("case", CASES)
def test_a_problem_is_refused_with_file_field_and_fix(tmp_path: Path, case: str) -> None:
    agents, problem, fix = CASES[case]
    path = config(tmp_path, *agents(tmp_path))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    first, *lines = str(info.value).splitlines()
    assert first == f"{path}: 1 problem(s) found before start"
    assert len(lines) == 2 and re.search(problem, lines[0]) and re.search(fix, lines[1]), str(info.value)


def test_every_problem_of_every_agent_is_named_at_once(tmp_path: Path) -> None:
    bad = table(tmp_path / "t.toml", ("anger", "angry", "face", ["strike_right", "wave"]), LOVE)
    path = config(tmp_path, ("responder", RESPONDER, {"lesson": str(bad)}), ("evaluator", EVALUATOR, {}),
                  ("teacher", TEACHER, {"lesson": "table1", "actions": ["wave"], "teach": ["envy"]}))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    first, *lines = str(info.value).splitlines()
    assert first == f"{path}: 3 problem(s) found before start"
    assert [line.split(":")[0].strip() for line in lines[::2]] == [
        "agents[0] (responder).params.lesson", "agents[2] (teacher).params.actions",
        "agents[2] (teacher).params.teach"]


def test_cil_launch_refuses_before_any_agent_starts_and_check_says_ok(tmp_path: Path) -> None:
    bad = config(tmp_path, ("teacher", TEACHER, {"lesson": "table1", "actions": ["wave"]}))
    checked = run_cil("launch", "--check", str(bad))
    assert (checked.returncode, checked.stdout) == (2, ""), checked.stderr
    assert checked.stderr.startswith(f"cil launch: {bad}: 1 problem(s) found before start\n"
                                     "  agents[0] (teacher).params.actions: actions ['wave']"), checked.stderr
    assert "\n    fix: name actions of the lesson" in checked.stderr
    launched = run_cil("launch", str(bad), "--out", str(tmp_path / "run"))
    assert (launched.returncode, launched.stderr, launched.stdout) == (2, checked.stderr, "")  # no bus, no agent
    assert not (tmp_path / "run").exists()
    shipped = run_cil("launch", "--check", "default")
    assert (shipped.returncode, shipped.stdout) == (0, "ok\n"), shipped.stderr


def test_every_shipped_config_is_checked_without_robot_vision_or_learning_libraries(tmp_path: Path) -> None:
    """In a fresh interpreter, as the launcher: load (parse, validate, check) every shipped config."""
    home = tmp_path / "home"  # config/secure.toml reads ~/.config/cil/credentials.txt
    credentials = home / ".config" / "cil" / "credentials.txt"
    credentials.parent.mkdir(parents=True)
    credentials.write_text("".join(f"{user}:{user}-secret\n" for user in (
        "launcher", "body", "responder", "perception", "memory", "evaluator", "teacher", "teacher2", "ops")))
    script = """
import json, sys
from cil.runtime.config import load_config
from cil.runtime.config_files import shipped_configs
heavy = sys.argv[1:]
checked = {name: len(load_config(path).agents) for name, path in shipped_configs().items()}
loaded = [m for m in heavy if m in sys.modules]
import cil.agents.memory._hmmlearn_fit, cil.agents.perception.detector  # the probe: cores that load them
print(json.dumps({"checked": checked, "loaded": loaded, "probe": [m for m in heavy if m in sys.modules]}))
"""
    result = subprocess.run([sys.executable, "-c", script, *HEAVY], cwd=REPO, env={**child_env(), "HOME": str(home)},
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout)
    assert set(found["checked"]) >= {"default", "paper", "fleet", "replay", "secure"} and all(found["checked"].values())
    assert found["loaded"] == []
    assert {"hmmlearn", "scipy", "sklearn", "cv2"} <= set(found["probe"])  # so the check above can see them


async def test_an_agent_asked_to_start_with_params_its_check_refuses_does_not_start(tmp_path: Path) -> None:
    """``serve_agent`` runs the check too (an agent started by other means than a launch), before
    it opens a session: nothing to connect to here, and nothing is tried."""
    context = AgentContext(name="teacher", cls_path=TEACHER, namespace="test", run_dir=tmp_path,
                           zenoh=ZenohSettings(mode="client", connect=[f"tcp/127.0.0.1:{free_port()}"]))
    with pytest.raises(ProblemsFound, match=r"^agent 'teacher'\.params\.actions: actions \['wave'\] are not in"):
        await asyncio.wait_for(serve_agent(TeacherAgent, context, TeacherParams(lesson="table1", actions=["wave"])), 10)


@pytest.mark.integration
@pytest.mark.parametrize("agent_cls, params, error, match", [
    (FailingSetupAgent, None, OSError, "no camera on this robot"),
    # one action: the check finds nothing wrong with the lesson, the recogniser needs two to choose from
    (ResponderAgent, lambda d: ResponderParams(lesson=table(d / "one.toml", ANGER), templates_per_action=1),
     ValueError, r"need templates of at least 2 actions"),
], ids=["support agent", "responder"])
async def test_an_agent_whose_setup_failed_ends_with_that_error_only(endpoint, tmp_path, caplog, agent_cls, params,
                                                                     error, match) -> None:
    """Its teardown, which may use what setup would have made, does not run (it added "object has
    no attribute 'pending'" to the responder's error)."""
    router = open_session(ZenohSettings(mode="router", listen=[endpoint]))
    context = AgentContext(name="failing", cls_path=f"{agent_cls.__module__}:{agent_cls.__name__}", namespace="test",
                           zenoh=ZenohSettings(connect=[endpoint]), run_dir=tmp_path)
    try:
        with caplog.at_level(logging.INFO), pytest.raises(error, match=match):
            await serve_agent(agent_cls, context, params(tmp_path) if params else agent_cls.Params())
    finally:
        router.close()
    assert [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING] == []
