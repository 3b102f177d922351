"""What a run of the paper's protocol amounts to: Tables II-III statistics, results.json, report.md, figures.

Pure bookkeeping over per-fold results (no memory, no bus), shared by the offline experiment and
the live run's evaluator agent, so both write the same files with the same keys.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from cil.evaluation.report import write_figures, write_report


#: The columns every configuration and baseline reports per fold (experiment.baselines.evaluate).
COLUMNS = ("accuracy", "models_kept", "models_consulted", "recognition_ms", "converged_after", "memory_bytes")


def column_stats(folds: list[dict]) -> dict:
    """Mean and std (over folds) of each of COLUMNS that the folds carry, as ``<column>_mean/_std``."""
    ddof = 1 if len(folds) > 1 else 0
    stats: dict[str, float] = {}
    for column in COLUMNS:
        if all(column in f for f in folds):
            values = np.array([f[column] for f in folds], dtype=float)
            stats[f"{column}_mean"] = float(values.mean())
            stats[f"{column}_std"] = float(values.std(ddof=ddof))
    return stats


def baseline_stats(fold_results: list[dict]) -> dict[str, dict]:
    """Per baseline (present in every fold): its column statistics and its per-fold rows."""
    names = [n for n in fold_results[0].get("baselines", {}) if all(n in f.get("baselines", {}) for f in fold_results)]
    out = {}
    for name in names:
        rows = [{"seed": f.get("seed"), "fold": f["fold"], **f["baselines"][name]} for f in fold_results]
        out[name] = {**column_stats(rows), "folds": rows}
    return out


def summarise(fold_results: list[dict], concept_of_effect: dict[str, str], extra: dict, out_dir: Path) -> dict:
    """Tables II-III statistics over folds; writes results.json, report.md and Figs. 4-5.

    Shared by the offline experiment and the live run's evaluator, so both write the same
    files with the same keys (the live run adds its regeneration results through ``extra``).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    accuracy = np.array([r["accuracy"] for r in fold_results])
    wm = np.array([r["wm_size"] for r in fold_results])
    ltm = np.array([r["ltm_size"] for r in fold_results])
    ddof = 1 if len(fold_results) > 1 else 0
    results = {
        "accuracy_mean": float(accuracy.mean()),
        "accuracy_std": float(accuracy.std(ddof=ddof)),
        "wm_mean": float(wm.mean()),
        "wm_std": float(wm.std(ddof=ddof)),
        "ltm_mean": float(ltm.mean()),
        "ltm_std": float(ltm.std(ddof=ddof)),
        "converged_after_max": max(r["converged_after"] for r in fold_results),
        **column_stats(fold_results),
        "concepts": list(concept_of_effect.values()),
        "concept_of_effect": dict(concept_of_effect),
        "folds": [{k: v for k, v in r.items() if k != "baselines"} for r in fold_results],
        **extra,
    }
    baselines = baseline_stats(fold_results)
    if baselines:
        results["baselines"] = baselines
    results["mds_fit"] = write_figures(results, out_dir, concept_of_effect)
    (out_dir / "results.json").write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    write_report(results, out_dir / "report.md")
    return results
