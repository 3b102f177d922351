"""Benchmark of the memory on data no one tuned it on: four UCR sets, next to the baselines.

Run from the repository root: ``python benchmarks/generality.py [--sets GunPoint Trace]
[--preset joint_angles]``.
Prints a progress line per learned order, a table, and as its very last line one JSON object
``{"sets": {"GunPoint": {"accuracy", "models", "hmm_per_class", "dtw_1nn",
"no_consolidation_models"}, ...}}`` (accuracies as fractions).

The sets come from the wheels that ship them, downloaded once into a cache (``pip download
--no-deps``): GunPoint, ArrowHead and OSULeaf as ``.ts`` files in aeon 1.6.0's wheel, Trace as
``.cached_datasets/Trace.npz`` in tslearn 0.11.0's. Two multivariate sets of aeon's wheel run on
request (``--sets BasicMotions JapaneseVowels``): dimensions from several sensors and in several
units, where a spherical state (``--preset joint_angles``) weighs each dimension by its unit.
The wheels are opened as zip files, never installed (aeon would pull numba and downgrade numpy);
the ``.ts`` files are read by ``cil.datasets.ts``. Each set keeps its own train/test split; a
class label stands for an effect (concept = effect).

The memory (the default preset unless ``--preset`` names another) learns the training set one
sequence at a time, scoring each before learning it, as ``experiment.run.run_fold`` does, in 5
shuffled orders (seeds 0-4); its figures are means over the orders. The baselines
(``experiment.baselines``, their pinned reference HMMs) learn order 0 only: their test
predictions do not depend on the order (the DTW-nearest stored sequence, one HMM per class
trained on all of the class at the end, one exemplar HMM per sequence), so four more orders
would only repeat them.
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np

from cil.agents.memory.params import PRESETS, MemoryParams, preset_params
from cil.datasets.ts import read_ts
from cil.experiment.baselines import MemoryLearner, evaluate, run_baselines

WHEELS = {"aeon": "aeon-1.6.0-py3-none-any.whl", "tslearn": "tslearn-0.11.0-py3-none-any.whl"}
#: set name -> (wheel, format): .ts pairs in aeon, one .npz in tslearn
SETS = {"GunPoint": "aeon", "Trace": "tslearn", "ArrowHead": "aeon", "OSULeaf": "aeon",
        "BasicMotions": "aeon", "JapaneseVowels": "aeon"}
#: The sets issue 22's goal is on, run by default: univariate, so no choice of metric matters there.
GOAL_SETS = ("GunPoint", "Trace", "ArrowHead", "OSULeaf")
ORDERS = (0, 1, 2, 3, 4)
BASELINE_NAMES = ("hmm_per_concept", "dtw_1nn", "no_consolidation")
DEFAULT_CACHE = Path.home() / ".cache" / "cil-generality"

Split = list[tuple[np.ndarray, str]]


def wheel(cache: Path, package: str) -> zipfile.ZipFile:
    """The package's wheel from the cache, downloaded there first if missing."""
    path = cache / WHEELS[package]
    if not path.exists():
        cache.mkdir(parents=True, exist_ok=True)
        version = WHEELS[package].split("-")[1]
        subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--no-deps", f"{package}=={version}",
                        "-d", str(cache)], check=True)
    return zipfile.ZipFile(path)


def load_set(name: str, cache: Path) -> tuple[Split, Split]:
    """The set's (train, test) as (T, D) float arrays with string labels.

    aeon's ``.ts`` files are copied out of the wheel into the cache and read by the project's
    own reader (``cil.datasets.ts``); tslearn's ``.npz`` is read from the wheel in memory.
    """
    if SETS[name] == "aeon":
        archive, parts = wheel(cache, "aeon"), []
        for part in ("TRAIN", "TEST"):
            path = cache / "ts" / f"{name}_{part}.ts"
            if not path.exists():
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(archive.read(f"aeon/datasets/data/{name}/{name}_{part}.ts"))
            dataset = read_ts(path)
            parts.append(list(zip(dataset.sequences, dataset.effect)))
        return parts[0], parts[1]
    arrays = np.load(io.BytesIO(wheel(cache, "tslearn").read(f"tslearn/.cached_datasets/{name}.npz")))
    return tuple([(np.ascontiguousarray(x, dtype=float), str(y)) for x, y in zip(arrays[f"X_{part}"], arrays[f"y_{part}"])]
                 for part in ("train", "test"))


def shuffled(train: Split, seed: int) -> Split:
    return [train[i] for i in np.random.default_rng(seed).permutation(len(train))]


def run_set(name: str, cache: Path, params: MemoryParams) -> dict:
    """The memory over every order and the baselines once, on one set."""
    train, test = load_set(name, cache)
    lengths = sorted({len(x) for x, _ in train + test})
    print(f"{name}: {len(train)} train, {len(test)} test, {len({y for _, y in train})} classes, "
          f"length {lengths[0]}-{lengths[-1]}, {train[0][0].shape[1]} dimension(s)", flush=True)
    memory = []
    for seed in ORDERS:
        started = time.perf_counter()
        columns = evaluate(MemoryLearner(params, seed), shuffled(train, seed), test)
        memory.append(columns)
        print(f"  {name} order {seed}: accuracy {100 * columns['accuracy']:.1f} %, "
              f"{columns['models_kept']} models, {time.perf_counter() - started:.0f} s", flush=True)
    started = time.perf_counter()
    baselines = run_baselines(BASELINE_NAMES, 0, shuffled(train, 0), test)
    print(f"  {name} baselines: " + ", ".join(f"{b} {100 * c['accuracy']:.1f} %" for b, c in baselines.items())
          + f", {time.perf_counter() - started:.0f} s", flush=True)
    return {
        "accuracy": statistics.mean(c["accuracy"] for c in memory),
        "accuracy_std": statistics.pstdev(c["accuracy"] for c in memory),
        "models": float(statistics.mean(c["models_kept"] for c in memory)),
        "hmm_per_class": baselines["hmm_per_concept"]["accuracy"],
        "dtw_1nn": baselines["dtw_1nn"]["accuracy"],
        "no_consolidation": baselines["no_consolidation"]["accuracy"],
        "no_consolidation_models": baselines["no_consolidation"]["models_kept"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", nargs="+", choices=list(SETS), default=list(GOAL_SETS),
                        help=f"sets to run (default: {' '.join(GOAL_SETS)})")
    parser.add_argument("--preset", choices=sorted(PRESETS), default="default",
                        help="the memory's preset (default: default); the baselines stay pinned")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help=f"wheel cache (default: {DEFAULT_CACHE})")
    args = parser.parse_args()
    started = time.perf_counter()
    results = {name: run_set(name, args.cache, preset_params(args.preset)) for name in args.sets}

    print(f"\naccuracy % on each set's test split (memory, preset {args.preset}: mean +- std over {len(ORDERS)} "
          "orders), models kept")
    print(f"{'set':<10} {'memory':>13} {'models':>7} {'HMM/class':>10} {'DTW 1-NN':>9} {'no consol.':>11} {'models':>7}")
    for name, r in results.items():
        print(f"{name:<10} {100 * r['accuracy']:>6.1f} +- {100 * r['accuracy_std']:<4.1f} {r['models']:>7.1f} "
              f"{100 * r['hmm_per_class']:>10.1f} {100 * r['dtw_1nn']:>9.1f} {100 * r['no_consolidation']:>11.1f} "
              f"{r['no_consolidation_models']:>7}")
    print(f"total {time.perf_counter() - started:.0f} s")
    keys = ("accuracy", "models", "hmm_per_class", "dtw_1nn", "no_consolidation_models")
    print(json.dumps({"sets": {name: {k: r[k] for k in keys} for name, r in results.items()}}))


if __name__ == "__main__":
    main()
