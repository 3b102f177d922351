"""Baselines on the experiment's folds: each learner's columns exist, agree with what it keeps, and are sane."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cil.behaviours.protocol import fold_plan
from cil.experiment import BASELINE_NAMES
from cil.experiment.baselines import BASELINES, evaluate, run_baselines
from cil.experiment.run import run_experiment
from cil.evaluation.summary import COLUMNS
from cil.experiment.synthetic import synthetic_dataset


@pytest.fixture(scope="module")
def dataset():
    return synthetic_dataset(per_action=3, seed=0)


@pytest.fixture(scope="module")
def split(dataset):
    plan = fold_plan(dataset.action, 3, seed=0)[0]
    train = [(dataset.sequences[i], dataset.effect[i]) for i in plan.train_order]
    test = [(dataset.sequences[i], dataset.effect[i]) for i in plan.test]
    return train, test


@pytest.fixture(scope="module")
def columns(split):
    return run_baselines(list(BASELINES), 0, *split)


def test_each_baseline_reports_every_column(columns, split) -> None:
    train, _ = split
    assert set(columns) == {"no_consolidation", "hmm_per_concept", "dtw_1nn"}
    for name, c in columns.items():
        assert set(c) >= set(COLUMNS) | {"scores"}, name
        assert len(c["scores"]) == len(train) and c["scores"][0] == -1  # nothing known before the first
        assert 0 <= c["converged_after"] <= len(train)
        assert c["recognition_ms"] > 0 and c["memory_bytes"] > 1000


def test_baselines_keep_what_their_mechanism_says(columns, split) -> None:
    train, _ = split
    assert columns["no_consolidation"]["models_kept"] == len(train)  # every demonstration an exemplar
    assert columns["no_consolidation"]["models_consulted"] == len(train)
    assert columns["hmm_per_concept"]["models_kept"] == 5  # one HMM per concept of Table I
    assert columns["dtw_1nn"]["models_kept"] == len(train)
    # a stored demonstration costs about as much as an exemplar HMM with its member: same order of size
    assert columns["hmm_per_concept"]["memory_bytes"] < columns["no_consolidation"]["memory_bytes"]


def test_baselines_recognise_the_synthetic_gestures(columns) -> None:
    for name, c in columns.items():
        assert c["accuracy"] >= 0.8, name  # 2 demonstrations per action learned, 9 distinct gestures


def test_evaluate_is_deterministic_and_refuses_unknown_baselines(split, columns) -> None:
    again = evaluate(BASELINES["no_consolidation"](0), *split)
    assert {k: v for k, v in again.items() if k != "recognition_ms"} == {
        k: v for k, v in columns["no_consolidation"].items() if k != "recognition_ms"}
    with pytest.raises(ValueError, match=r"unknown baseline\(s\) \['knn'\]"):
        run_baselines(["knn"], 0, *split)


def test_results_json_and_report_carry_the_baselines_of_the_same_folds(dataset, tmp_path: Path) -> None:
    results = run_experiment(dataset, folds=3, seed=0, out_dir=tmp_path, workers=1,
                             baselines=("no_consolidation", "hmm_per_concept"))
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert set(on_disk["baselines"]) == {"no_consolidation", "hmm_per_concept"}
    for name, stats in on_disk["baselines"].items():
        assert {f"{c}_mean" for c in COLUMNS} <= set(stats)
        assert [(f["seed"], f["fold"]) for f in stats["folds"]] == [(0, k) for k in range(3)]
        assert stats["accuracy_mean"] == pytest.approx(sum(f["accuracy"] for f in stats["folds"]) / 3)
    # the configuration itself: its models kept are its WM + LTM, fold by fold
    for fold in results["folds"]:
        assert fold["models_kept"] == fold["wm_size"] + fold["ltm_size"]
        assert "baselines" not in fold
    assert on_disk["baselines"]["no_consolidation"]["models_kept_mean"] == 18  # 27 demonstrations, 2/3 learned
    report = (tmp_path / "report.md").read_text()
    assert "## Baselines" in report and "| no_consolidation | " in report and "| this configuration | " in report


def test_the_experiments_parent_process_loads_no_hmmlearn() -> None:
    """The command and the fold scheduler import no memory core: the workers that learn do (2 s each)."""
    assert tuple(BASELINES) == BASELINE_NAMES
    probe = ("import sys, cil.experiment.cli, cil.experiment.run; "
             "print([m for m in ('hmmlearn', 'sklearn', 'scipy') if m in sys.modules])")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, check=True)
    assert result.stdout.strip() == "[]"
