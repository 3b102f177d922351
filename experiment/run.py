"""The paper's offline evaluation (section IV-A): k-fold cross validation of the concept memory.

Protocol: demonstrations are split into folds stratified by action (seeded). For each fold the
memory learns the other folds' demonstrations one at a time in a seeded shuffled order,
scoring each one *before* learning it (+1 if its effect is recognised, -1 if wrong or
unknown: Fig. 4), then classifies the held-out fold (Table III's accuracy). The baselines of
``experiment.baselines`` learn the same folds in the same order. Several seeds (each its own
recorded dataset, split and order) pool their folds. Folds are independent, so they run in
parallel processes; results are gathered by (seed, fold), so they do not depend on which
process finished first.
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from cil.agents.memory.params import MemoryParams
from cil.behaviours.lesson import Lesson, default_lesson
from cil.behaviours.dataset import DemoDataset
from cil.behaviours.protocol import fold_plan
from cil.evaluation.report import pyplot
from cil.evaluation.summary import summarise


def run_fold(
    fold: int,
    train: list[tuple[np.ndarray, str]],
    test: list[tuple[np.ndarray, str]],
    params_json: dict,
    seed: int,
    baselines: Sequence[str] = (),
) -> dict:
    """Learn ``train`` in order (scoring each demonstration first), then classify ``test``.

    ``baselines`` (names of ``experiment.baselines.BASELINES``) learn the same split too;
    their columns land under the fold's ``"baselines"``.
    """
    # Imported here, where folds are learned: a parent that hands folds to worker processes loads
    # none of the learners before its workers do.
    from cil.experiment.baselines import MemoryLearner, evaluate, run_baselines

    started = time.perf_counter()
    params = MemoryParams.model_validate(params_json)
    learner = MemoryLearner(params, seed)
    columns = evaluate(learner, train, test)
    memory = learner.memory
    distances = memory.prototype_distances()
    seconds = time.perf_counter() - started
    result = {
        "fold": fold,
        "seed": seed,
        **columns,
        "wm_size": memory.wm_size,
        "ltm_size": memory.ltm_size,
        "prototypes_per_effect": memory.prototypes_per_effect(),
        "seconds": seconds,
        "prototype_effects": list(distances.effects),
        "prototype_distances": distances.distances.tolist(),
    }
    if baselines:
        result["baselines"] = run_baselines(baselines, seed, train, test)
    return result


def run_experiment(
    dataset: DemoDataset,
    folds: int = 5,
    seed: int = 0,
    *,
    out_dir: Path,
    params: MemoryParams | None = None,
    progress: Callable[[str], None] | None = None,
    workers: int = 2,
    table: Lesson | None = None,
    baselines: Sequence[str] = (),
) -> dict:
    """Run the k-fold experiment, write results.json, report.md and the two figures; return results."""
    return run_seeds({seed: dataset}, folds, out_dir=out_dir, params=params, progress=progress,
                     workers=workers, table=table, baselines=baselines)


def fold_jobs(dataset: DemoDataset, folds: int, seed: int, params: MemoryParams, baselines: Sequence[str]) -> list[tuple]:
    """run_fold's arguments for every fold of one seed's split."""
    return [
        (
            k,
            [(dataset.sequences[i], dataset.effect[i]) for i in plan.train_order],
            [(dataset.sequences[i], dataset.effect[i]) for i in plan.test],
            params.model_dump(mode="json"),
            seed,
            tuple(baselines),
        )
        for k, plan in enumerate(fold_plan(dataset.action, folds, seed))
    ]


def split_job(train: DemoDataset, test: DemoDataset, seed: int, params: MemoryParams,
              baselines: Sequence[str]) -> tuple:
    """run_fold's arguments for an archive's own split: every ``train`` demonstration learned, in an
    order shuffled by ``seed`` (an archive's file is often sorted by class, which incremental
    learning would meet one concept at a time), then ``test`` classified in its file's order."""
    order = np.random.default_rng([seed, 0]).permutation(len(train))
    return (0, [(train.sequences[i], train.effect[i]) for i in order],
            [(test.sequences[i], test.effect[i]) for i in range(len(test))], params.model_dump(mode="json"), seed,
            tuple(baselines))


def run_seeds(
    datasets: Mapping[int, DemoDataset],
    folds: int = 5,
    *,
    out_dir: Path,
    params: MemoryParams | None = None,
    progress: Callable[[str], None] | None = None,
    workers: int = 2,
    table: Lesson | None = None,
    baselines: Sequence[str] = (),
) -> dict:
    """The k-fold experiment on each seed's dataset, all folds pooled into one results.json.

    Statistics (mean +- std) are over every (seed, fold); each fold records its seed.
    """
    started = time.perf_counter()
    params = params or MemoryParams()
    jobs = [job for seed, dataset in datasets.items() for job in fold_jobs(dataset, folds, seed, params, baselines)]
    first = next(iter(datasets.values()))
    return _run_and_summarise(jobs, list(datasets.values()), len(first), list(datasets), params, out_dir, progress,
                              workers, table, started)


def run_split(
    train: DemoDataset,
    test: DemoDataset,
    seed: int = 0,
    *,
    out_dir: Path,
    params: MemoryParams | None = None,
    progress: Callable[[str], None] | None = None,
    workers: int = 2,
    table: Lesson | None = None,
    baselines: Sequence[str] = (),
) -> dict:
    """An archive's own train/test split instead of folds (``split_job``): results.json as the
    k-fold's, with one fold."""
    started = time.perf_counter()
    params = params or MemoryParams()
    jobs = [split_job(train, test, seed, params, baselines)]
    return _run_and_summarise(jobs, [train, test], len(train) + len(test), [seed], params, out_dir, progress,
                              workers, table, started)


def _run_and_summarise(jobs: list[tuple], datasets: list[DemoDataset], n_demonstrations: int, seeds: list[int],
                       params: MemoryParams, out_dir: Path, progress: Callable[[str], None] | None, workers: int,
                       table: Lesson | None, started: float) -> dict:
    """Run the folds' jobs and write results.json, report.md and the figures for them (``datasets``:
    where the labels come from; ``n_demonstrations``: what one seed's experiment holds)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fold_results = _run_all(jobs, workers, progress)

    table = table or default_lesson()
    effects = [e for dataset in datasets for e in dataset.effect]
    if set(effects) <= set(table.effects):  # Table I order for the report's columns
        concept_of_effect = {e.effect: e.name for e in table.concept if e.effect in effects}
    else:
        concept_of_effect = {e: c for dataset in datasets for e, c in zip(dataset.effect, dataset.concept)}
    for result in fold_results:
        per_effect = result.pop("prototypes_per_effect")
        result["prototypes_per_concept"] = {c: per_effect.get(e, 0) for e, c in concept_of_effect.items()}
    extra = {
        "n_actions": len({a for dataset in datasets for a in dataset.action}),
        "n_demonstrations": n_demonstrations,
        "params": params.model_dump(mode="json"),
        "seed": seeds[0],
        "seeds": seeds,
        "workers": workers,
        "seconds": time.perf_counter() - started,
    }
    return summarise(fold_results, concept_of_effect, extra, out_dir)


def pool_size(jobs: int, workers: int) -> int:
    """Processes for ``jobs`` folds on ``workers`` cores: one more than the cores when the folds
    do not divide evenly among them. With 5 folds on 2 cores, 2 processes learn 2 rounds of 2
    folds and then 1 fold while the other core idles: 3 folds' time. With 3 processes the OS
    shares both cores throughout: 2.5 folds' time (docs/memory.md, "The offline experiment's
    time"). A fold never waits for another's results, so sharing a core changes no figure."""
    return min(jobs, workers + (jobs % workers != 0))


def _run_all(jobs: list[tuple], workers: int, progress: Callable[[str], None] | None) -> list[dict]:
    """Run the folds inline (workers <= 1) or on a spawn-started process pool (``pool_size``)."""

    per_seed = len({job[0] for job in jobs})

    def report(result: dict) -> None:
        if progress is not None:
            seed = f"seed {result['seed']} " if per_seed != len(jobs) else ""
            progress(
                f"{seed}fold {result['fold'] + 1}/{per_seed}: accuracy {100 * result['accuracy']:.1f}%, "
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
        with ProcessPoolExecutor(max_workers=pool_size(len(jobs), workers), mp_context=context) as pool:
            futures = [pool.submit(run_fold, *job) for job in jobs]
            pyplot()  # the figures' library loads while the workers learn, not after them (1 s here)
            for future in futures:
                results.append(future.result())
                report(results[-1])
    order = {(job[4], job[0]): n for n, job in enumerate(jobs)}
    return sorted(results, key=lambda r: order[r["seed"], r["fold"]])
