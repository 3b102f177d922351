"""The paper's offline evaluation (section IV-A): k-fold cross validation of the concept memory.

Protocol: demonstrations are split into folds stratified by action (seeded). For each fold the
memory learns the other folds' demonstrations one at a time in a seeded shuffled order,
scoring each one *before* learning it (+1 if its effect is recognised, -1 if wrong or
unknown: Fig. 4), then classifies the held-out fold (Table III's accuracy). Folds are
independent, so they run in parallel processes; results are gathered by fold index, so they
do not depend on which process finished first.
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from agents.memory.memory import ConceptMemory
from agents.memory.params import MemoryParams
from behaviours.concepts import ConceptTable, default_concept_table
from behaviours.dataset import DemoDataset
from behaviours.protocol import fold_plan
from experiment.summary import convergence_index, summarise


def run_fold(
    fold: int,
    train: list[tuple[np.ndarray, str]],
    test: list[tuple[np.ndarray, str]],
    params_json: dict,
    seed: int,
) -> dict:
    """Learn ``train`` in order (scoring each demonstration first), then classify ``test``."""
    started = time.perf_counter()
    memory = ConceptMemory(MemoryParams.model_validate(params_json), seed=seed)
    scores = []
    for x, effect in train:
        scores.append(1 if memory.recognize(x).effect == effect else -1)
        memory.observe(x, effect)
    correct = sum(memory.recognize(x).effect == effect for x, effect in test)
    distances = memory.prototype_distances()
    return {
        "fold": fold,
        "accuracy": correct / len(test),
        "wm_size": memory.wm_size,
        "ltm_size": memory.ltm_size,
        "prototypes_per_effect": memory.prototypes_per_effect(),
        "scores": scores,
        "converged_after": convergence_index(scores),
        "seconds": time.perf_counter() - started,
        "prototype_effects": list(distances.effects),
        "prototype_distances": distances.distances.tolist(),
    }


def run_experiment(
    dataset: DemoDataset,
    folds: int = 5,
    seed: int = 0,
    *,
    out_dir: Path,
    params: MemoryParams | None = None,
    progress: Callable[[str], None] | None = None,
    workers: int = 2,
    table: ConceptTable | None = None,
) -> dict:
    """Run the k-fold experiment, write results.json, report.md and the two figures; return results."""
    started = time.perf_counter()
    params = params or MemoryParams()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = []
    for k, plan in enumerate(fold_plan(dataset.action, folds, seed)):
        jobs.append((
            k,
            [(dataset.sequences[i], dataset.effect[i]) for i in plan.train_order],
            [(dataset.sequences[i], dataset.effect[i]) for i in plan.test],
            params.model_dump(mode="json"),
            seed,
        ))
    fold_results = _run_all(jobs, workers, progress)

    table = table or default_concept_table()
    if set(dataset.effect) <= set(table.effects):  # Table I order for the report's columns
        concept_of_effect = {e.effect: e.name for e in table.concept if e.effect in dataset.effect}
    else:
        concept_of_effect = dict(zip(dataset.effect, dataset.concept))
    for result in fold_results:
        per_effect = result.pop("prototypes_per_effect")
        result["prototypes_per_concept"] = {c: per_effect.get(e, 0) for e, c in concept_of_effect.items()}
    extra = {
        "n_actions": len(set(dataset.action)),
        "n_demonstrations": len(dataset),
        "params": params.model_dump(mode="json"),
        "seed": seed,
        "workers": workers,
        "seconds": time.perf_counter() - started,
    }
    return summarise(fold_results, concept_of_effect, extra, out_dir)


def _run_all(jobs: list[tuple], workers: int, progress: Callable[[str], None] | None) -> list[dict]:
    """Run the folds inline (workers <= 1) or on a spawn-started process pool."""

    def report(result: dict) -> None:
        if progress is not None:
            progress(
                f"fold {result['fold'] + 1}/{len(jobs)}: accuracy {100 * result['accuracy']:.1f}%, "
                f"WM {result['wm_size']}, LTM {result['ltm_size']}, "
                f"scores +1 after {result['converged_after']} demos, {result['seconds']:.1f} s"
            )

    results: list[dict] = []
    if workers <= 1:
        for job in jobs:
            results.append(run_fold(*job))
            report(results[-1])
    else:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=context) as pool:
            futures = [pool.submit(run_fold, *job) for job in jobs]
            for future in futures:
                results.append(future.result())
                report(results[-1])
    return sorted(results, key=lambda r: r["fold"])
