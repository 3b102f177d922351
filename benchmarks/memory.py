"""Benchmark of the concept memory: recognition, consolidation and the offline experiment.

Run from the repository root: ``python benchmarks/memory.py [--quick]``. Prints a table and,
as its very last line, one JSON object (``recognize_speedup_100``, ``experiment_seconds``, ...)
for CI or a README to pick up.

- Which compiled kernels the install built (docs/memory.md "Speed"); without them the same
  measurements run the numpy forward pass and hmmlearn's own scaled passes.
- Recognition: one sequence scored against 10, 100 and 1000 prototypes by the memory's batched
  forward pass, next to a loop of hmmlearn ``GaussianHMM.score`` calls over the same models
  (medians of repeats, and their ratio).
- Consolidation: one clustering run (eqs. 8-10 and retraining) against the concept's size.
- Experiment: wall time of the whole offline 5-fold experiment, on the simulated NAO dataset
  when ``sim.recording`` is importable, else on synthetic gestures (the output says which).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # imported where used: the experiment's spawned workers import this script again
    from hmmlearn.hmm import GaussianHMM

from cil.agents.memory import ConceptMemory, MemoryParams  # noqa: E402
from cil.agents.memory._blas import single_blas_thread  # noqa: E402
from cil.agents.memory._forward import ModelBank  # noqa: E402
from cil.agents.memory._train import fit_hmm  # noqa: E402
from cil.experiment.run import run_experiment  # noqa: E402
from cil.experiment.synthetic import KEYFRAMES, gesture, synthetic_dataset  # noqa: E402


def _compiled_kernels() -> list[str]:
    """Which of the memory's C kernels this install built: the figures depend on it."""
    from cil.agents.memory import _baum_welch, _forward

    built = {"forward": _forward._kernel, "scaling": _baum_welch._scaling_kernel}
    return [name for name, module in built.items() if module is not None]


def median_seconds(func: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        func()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def hmmlearn_models(models) -> list[GaussianHMM]:
    # Here, not at the top: each worker of the timed experiment re-imports this script (spawn),
    # and would pay hmmlearn's 2.4 s of imports, which the memory itself no longer makes.
    from hmmlearn.hmm import GaussianHMM

    out = []
    for m in models:
        h = GaussianHMM(n_components=m.n_states, covariance_type="full")
        h.startprob_, h.transmat_, h.means_, h.covars_ = m.startprob, m.transmat, m.means, m.covars
        out.append(h)
    return out


@single_blas_thread
def bench_recognition(counts: list[int], repeats: int) -> list[dict]:
    """Both sides on one BLAS thread, as the memory itself runs."""
    rng = np.random.default_rng(0)
    actions = sorted(KEYFRAMES)
    base = [fit_hmm([gesture(actions[i % len(actions)], rng)], MemoryParams()) for i in range(min(60, max(counts)))]
    x = gesture("heart_sign", rng)
    rows = []
    for n in counts:
        models = [base[i % len(base)] for i in range(n)]
        bank = ModelBank.stack(models)
        reference = hmmlearn_models(models)
        np.testing.assert_allclose(bank.log_likelihood(x), [h.score(x) for h in reference], rtol=1e-9, atol=1e-6)
        batched = median_seconds(lambda: bank.log_likelihood(x), repeats)
        looped = median_seconds(lambda: [h.score(x) for h in reference], max(3, repeats // 3))
        rows.append({"prototypes": n, "batched_ms": 1e3 * batched, "hmmlearn_ms": 1e3 * looped, "speedup": looped / batched})
    return rows


def bench_consolidation(sizes: list[int], repeats: int) -> list[dict]:
    """One concept of two actions with ``size`` exemplars; time ``consolidate`` on copies."""
    rows = []
    for size in sizes:
        rng = np.random.default_rng(size)
        memory = ConceptMemory(MemoryParams(), seed=0)
        for k in range(size):
            memory.observe(gesture(("strike_right", "strike_left")[k % 2], rng), "angry", consolidate=False)
        seconds = median_seconds(lambda: memory.copy().consolidate("angry"), repeats)
        rows.append({"elements": size, "consolidate_ms": 1e3 * seconds})
    return rows


def experiment_dataset():
    try:
        from cil.sim.recording import record_dataset
    except ImportError as exc:
        return synthetic_dataset(per_action=15, seed=0), f"synthetic (sim.recording not importable: {exc})", 0.0
    started = time.perf_counter()
    dataset = record_dataset(per_action=15, seed=0)
    return dataset, "simulated NAO (sim.recording.record_dataset, 15 per action, seed 0)", time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, no 1000-prototype row")
    args = parser.parse_args()
    repeats = 5 if args.quick else 15
    counts = [10, 100] if args.quick else [10, 100, 1000]

    kernels = _compiled_kernels()
    print(f"compiled kernels: {', '.join(kernels) or 'none (no C compiler at install: numpy and hmmlearn passes)'}\n")
    recognition = bench_recognition(counts, repeats)
    print("recognition of one 150-frame sequence (median ms)")
    print(f"{'prototypes':>10} {'batched':>10} {'hmmlearn loop':>14} {'speedup':>8}")
    for r in recognition:
        print(f"{r['prototypes']:>10} {r['batched_ms']:>10.2f} {r['hmmlearn_ms']:>14.2f} {r['speedup']:>7.1f}x")

    consolidation = bench_consolidation([4, 8, 16], max(3, repeats // 3))
    print("\nconsolidation of one concept (median ms)")
    print(f"{'elements':>10} {'consolidate':>12}")
    for r in consolidation:
        print(f"{r['elements']:>10} {r['consolidate_ms']:>12.1f}")

    dataset, source, record_seconds = experiment_dataset()
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        results = run_experiment(dataset, folds=5, seed=0, out_dir=Path(out))
        experiment_seconds = time.perf_counter() - started
    print(f"\noffline 5-fold experiment on {source}")
    if record_seconds:
        print(f"  recording: {record_seconds:.1f} s")
    print(f"  experiment: {experiment_seconds:.1f} s, accuracy {100 * results['accuracy_mean']:.1f}%, "
          f"WM {results['wm_mean']:.1f}, LTM per fold {[f['ltm_size'] for f in results['folds']]}")

    summary = {
        f"recognize_speedup_{r['prototypes']}": round(r["speedup"], 2) for r in recognition
    } | {
        f"recognize_ms_{r['prototypes']}": round(r["batched_ms"], 3) for r in recognition
    } | {
        f"consolidate_ms_{r['elements']}": round(r["consolidate_ms"], 1) for r in consolidation
    } | {
        "experiment_seconds": round(experiment_seconds, 2),
        "recording_seconds": round(record_seconds, 2),
        "experiment_dataset": "nao" if record_seconds else "synthetic",
        "accuracy_mean": results["accuracy_mean"],
        "ltm_sizes": [f["ltm_size"] for f in results["folds"]],
        "compiled_kernels": kernels,
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
