"""The offline k-fold experiment: protocol, outputs and determinism."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cil.experiment.run import pool_size, run_experiment
from cil.evaluation.folds import convergence_index
from cil.behaviours.protocol import stratified_folds
from cil.experiment.synthetic import synthetic_dataset

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_stratified_folds_partition_every_action_evenly() -> None:
    actions = tuple(a for _ in range(5) for a in ("a", "b", "c"))
    folds = stratified_folds(actions, 5, seed=0)
    assert sorted(np.concatenate(folds).tolist()) == list(range(len(actions)))
    for fold in folds:
        assert sorted(actions[i] for i in fold) == ["a", "b", "c"]
    assert [f.tolist() for f in stratified_folds(actions, 5, seed=0)] == [f.tolist() for f in folds]
    assert [f.tolist() for f in stratified_folds(actions, 5, seed=1)] != [f.tolist() for f in folds]
    with pytest.raises(ValueError, match="folds must be >= 2"):
        stratified_folds(actions, 1, seed=0)


def test_convergence_index_counts_demonstrations_until_the_last_error() -> None:
    assert convergence_index([-1, 1, -1, 1, 1]) == 3
    assert convergence_index([1, 1]) == 0
    assert convergence_index([1, -1]) == 2


@pytest.fixture(scope="module")
def small_run(tmp_path_factory) -> tuple[dict, Path]:
    dataset = synthetic_dataset(per_action=4, seed=0)
    out = tmp_path_factory.mktemp("experiment")
    lines: list[str] = []
    results = run_experiment(dataset, folds=2, seed=0, out_dir=out, progress=lines.append, workers=1)
    results["progress"] = lines
    return results, out


def test_experiment_writes_results_report_and_figures(small_run) -> None:
    results, out = small_run
    on_disk = json.loads((out / "results.json").read_text())
    for key in ("accuracy_mean", "accuracy_std", "wm_mean", "wm_std", "ltm_mean", "ltm_std", "folds", "seconds", "params"):
        assert key in on_disk
    assert len(on_disk["folds"]) == 2
    for fold in on_disk["folds"]:
        assert set(fold) >= {"accuracy", "wm_size", "ltm_size", "prototypes_per_concept", "scores"}
        assert len(fold["scores"]) == 18 and set(fold["scores"]) <= {-1, 1}
        assert fold["scores"][0] == -1  # nothing is known before the first demonstration
        assert sum(fold["prototypes_per_concept"].values()) == fold["ltm_size"]
        assert 0.0 <= fold["accuracy"] <= 1.0
    assert on_disk["accuracy_mean"] == pytest.approx(np.mean([f["accuracy"] for f in on_disk["folds"]]))
    report = (out / "report.md").read_text()
    assert "Table II" in report and "Table III" in report and "18.00" in report
    for name in ("fig4_scores.png", "fig5_protosymbols.png"):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC
    assert len(results["progress"]) == 2 and results["progress"][0].startswith("fold 1/2")


def test_experiment_learns_the_synthetic_concepts(small_run) -> None:
    results, _ = small_run
    assert results["accuracy_mean"] >= 0.8  # 8 demonstrations per action are few, but enough
    assert results["concepts"] == ["anger", "unhappiness", "happiness", "love", "disgust"]


@pytest.mark.slow
def test_parallel_folds_give_the_same_results_as_inline(small_run, tmp_path: Path) -> None:
    results, _ = small_run
    dataset = synthetic_dataset(per_action=4, seed=0)
    parallel = run_experiment(dataset, folds=2, seed=0, out_dir=tmp_path, workers=2)
    timings = {"seconds", "recognition_ms"}
    for a, b in zip(results["folds"], parallel["folds"]):
        assert {k: v for k, v in a.items() if k not in timings} == {k: v for k, v in b.items() if k not in timings}


@pytest.mark.parametrize(("jobs", "workers", "processes"), [(5, 2, 3), (4, 2, 2), (1, 2, 1), (3, 2, 3), (5, 4, 5), (8, 4, 4)])
def test_folds_that_do_not_divide_evenly_get_one_process_more(jobs: int, workers: int, processes: int) -> None:
    """So that no core idles through the last round (5 folds on 2 cores: 2.5 folds' time, not 3)."""
    assert pool_size(jobs, workers) == processes
