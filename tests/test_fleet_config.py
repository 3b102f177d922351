"""The fleet's pieces that need no network: its config, the coordinator's params, the teachers' split."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from cil.agents.fleet.agent import FleetParams
from cil.agents.teacher.schedule import build_schedule, dataset_labels, only_training_of
from cil.behaviours.lesson import default_lesson
from cil.runtime.config import load_config

REPO = Path(__file__).resolve().parents[1]


def test_fleet_config_gives_each_robot_its_agents_and_one_shared_fold() -> None:
    cfg = load_config(REPO / "config" / "fleet.toml")
    assert cfg.launch.processes == "namespace"
    by_robot: dict[str, list[str]] = {}
    for spec in cfg.agents:
        by_robot.setdefault(cfg.namespace_of(spec), []).append(spec.name)
    assert by_robot == {"fleet": ["coordinator"],
                        **{ns: ["body", "responder", "perception", "memory", "teacher"] for ns in ("nao1", "nao2", "nao3")}}
    teachers = {cfg.namespace_of(s): s.params for s in cfg.agents if s.name == "teacher"}
    assert {(p["seed"], p["folds"], p["fold"], p["per_action"]) for p in teachers.values()} == {(0, 5, 0, 15)}
    assert [teachers[ns]["teach"] for ns in ("nao1", "nao2", "nao3")] == [
        ["anger", "unhappiness"], ["happiness", "love", "disgust"], []]


def test_teachers_split_the_training_set_by_concept_and_share_the_test() -> None:
    table = default_lesson()
    labels = dataset_labels(table.actions, 15)
    (episode,) = build_schedule(labels, protocol="folds", folds=5, fold=0, seed=0)
    anger = {a for a in table.actions if table.concept_of(a) in ("anger", "unhappiness")}
    (first,) = only_training_of((episode,), anger)
    (rest,) = only_training_of((episode,), set(table.actions) - anger)
    (none,) = only_training_of((episode,), set())
    train = lambda e: [lesson.demo_id for lesson in e.lessons if lesson.learn]  # noqa: E731
    test = lambda e: [lesson.demo_id for lesson in e.lessons if not lesson.learn]  # noqa: E731
    assert sorted(train(first) + train(rest)) == sorted(train(episode)) and not train(none)
    assert len(train(first)) == 48 and len(train(rest)) == 60  # 4 and 5 actions x 12 taught
    assert test(first) == test(rest) == test(none) == test(episode) and len(test(episode)) == 27


@pytest.mark.parametrize("params, match", [
    ({"robots": ["a", "b"], "exchange": [{"from": "a", "to": "c"}]}, r"exchange\[0\] names \['c'\]"),
    ({"robots": ["a"], "exchange": [{"from": "a", "to": "a"}]}, "from and to are both 'a'"),
    ({"robots": []}, "at least 1 item"),
])
def test_coordinator_params_name_known_robots(params: dict, match: str) -> None:
    with pytest.raises(ValidationError, match=match):
        FleetParams.model_validate(params)
