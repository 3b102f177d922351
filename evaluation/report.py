"""The experiment's human-readable outputs: report.md (Tables II and III) and Figs. 4 and 5.

Each table shows this run beside the paper's published numbers, so a reader sees at once
where the re-implementation agrees. matplotlib runs on the Agg backend: no display needed. It is
imported when a figure is first drawn (``pyplot``), not with this module: the evaluator's class
imports it, and a config check, which imports the class, must not load matplotlib.
"""

from __future__ import annotations

import functools
from pathlib import Path
from types import ModuleType

import numpy as np

from cil.evaluation.mds import classical_mds

#: Fig. 4 of the paper smooths the +-1 scores with a window of 10 demonstrations.
SMOOTHING_WINDOW = 10
#: Table II of the paper: prototypes per concept in experiments 1-5, columns as in Table I.
PAPER_CONCEPTS = ("anger", "unhappiness", "happiness", "love", "disgust")
PAPER_TABLE_II = ((2, 2, 1, 3, 2), (2, 2, 1, 3, 1), (2, 2, 2, 3, 2), (2, 2, 2, 3, 2), (2, 2, 2, 3, 1))
#: Table III of the paper: (mean, std) of accuracy %, WM size and LTM size.
PAPER_TABLE_III = {"accuracy": (100.00, 0.00), "wm": (18.00, 5.92), "ltm": (10.20, 0.84)}


@functools.cache
def pyplot() -> ModuleType:
    """matplotlib.pyplot on the Agg backend, imported once. An agent that draws at the end of a
    run calls it in its setup, so the import costs start-up time, not a pause at the end."""
    import matplotlib

    matplotlib.use("Agg")  # before pyplot: no display
    import matplotlib.pyplot as plt

    return plt


def smoothed_mean_scores(folds: list[dict]) -> np.ndarray:
    """Scores averaged over folds (up to the shortest fold), then a trailing mean of 10.

    Point i is the mean of demonstrations max(1, i-9)..i, so the curve starts at the first
    demonstration (the first nine points average what there is so far).
    """
    n = min(len(f["scores"]) for f in folds)
    mean = np.mean([f["scores"][:n] for f in folds], axis=0)
    sums = np.cumsum(mean)
    window_sums = sums - np.concatenate([np.zeros(SMOOTHING_WINDOW), sums[:-SMOOTHING_WINDOW]])[:n]
    return window_sums / np.minimum(np.arange(1, n + 1), SMOOTHING_WINDOW)


def concept_colour(concepts: list[str], concept: str) -> tuple:
    """One colour per concept, by its place in the concept table: the same in every run."""
    return pyplot().cm.tab10(concepts.index(concept) % 10)


def concept_label(concept: str, effect: str) -> str:
    """``anger (angry)``: figures and tables use concept names, results and recordings effect names."""
    return f"{concept} ({effect})"


def folds_text(n: int) -> str:
    return "1 fold" if n == 1 else f"mean of {n} folds"


def write_figures(results: dict, out_dir: Path, concept_of_effect: dict[str, str]) -> dict:
    """fig4_scores.png and fig5_protosymbols.png; returns the MDS fit of the last fold."""
    plt = pyplot()
    folds = results["folds"]
    curve = smoothed_mean_scores(folds)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(np.arange(1, len(curve) + 1), curve, label=f"trailing mean of {SMOOTHING_WINDOW}")
    ax.axhline(1.0, color="grey", lw=0.5)
    converged = max(f["converged_after"] for f in folds)
    ax.axvline(converged + 0.5, color="grey", ls="--", lw=0.8,
               label=f"every score +1 after demonstration {converged}")
    ax.set(xlabel="demonstration", ylabel=f"score ({folds_text(len(folds))})", ylim=(-1.05, 1.05),
           xlim=(0.5, len(curve) + 0.5))
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("Fig. 4: recorded scores over demonstrations")
    fig.tight_layout()
    fig.savefig(out_dir / "fig4_scores.png", dpi=120)
    plt.close(fig)

    last = results["folds"][-1]
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    mds = protosymbol_panel(ax, [concept_of_effect[e] for e in last["prototype_effects"]], last["prototype_distances"],
                            {c: e for e, c in concept_of_effect.items()})
    ax.set_title(f"Fig. 5: proto-symbol space, fold {last['fold'] + 1} (MDS fit {_fmt(mds['fit'])})")
    fig.tight_layout()
    fig.savefig(out_dir / "fig5_protosymbols.png", dpi=120)
    plt.close(fig)
    return mds


def protosymbol_panel(ax, concepts: list[str], distances: list[list[float]], effect_of: dict[str, str]) -> dict:
    """Classical MDS of one memory's prototype distances (each prototype's concept in ``concepts``) on
    a 3-D axis, one colour per concept (its place in the concept table, ``effect_of``'s order, so
    every panel and run agrees); returns the fit."""
    mds = {"fit": None, "dimensions": 0, "negative_eigenvalues": 0}
    if len(concepts) < 2:
        return mds
    embedding = classical_mds(np.array(distances), n_components=3)
    coords = np.zeros((len(concepts), 3))
    coords[:, : embedding.coords.shape[1]] = embedding.coords
    table = list(effect_of)
    for concept in sorted(set(concepts), key=table.index):
        mask = np.array([c == concept for c in concepts])
        ax.scatter(*coords[mask].T, color=concept_colour(table, concept), label=concept_label(concept, effect_of[concept]),
                   s=40)
    ax.legend(fontsize=8)
    return {
        "fit": embedding.fit,
        "dimensions": int(embedding.coords.shape[1]),
        "negative_eigenvalues": int((embedding.eigenvalues < 0).sum()),
    }


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f}"


def _header(results: dict) -> list[str]:
    """Title and what was run; a live run counts its demonstrations per fold, as its progress lines do."""
    folds = results["folds"]
    seed, seconds = _seeds(results), results["seconds"]
    if not results.get("live"):
        return ["# Offline concept-learning experiment", "",
                f"{results['n_demonstrations']} demonstrations of {results['n_actions']} actions, "
                f"{len(folds)}-fold cross validation, seed {seed}, {seconds:.1f} s."]
    counts = sorted({(len(f["scores"]), f["n_test"]) for f in folds})
    per_fold = "; ".join(f"{n_train + n_test} demonstrations ({n_train} learned, {n_test} held out)"
                         for n_train, n_test in counts)
    return ["# Live concept-learning run", "",
            f"Live, over the bus: {len(folds)} {'fold' if len(folds) == 1 else 'folds'} of the paper's protocol, "
            f"each {per_fold}, {results['n_actions']} actions, seed {seed}, {seconds:.1f} s."]


def write_report(results: dict, path: Path) -> None:
    concepts = results["concepts"]
    effect_of = {c: e for e, c in results["concept_of_effect"].items()}
    comparable = tuple(c.lower() for c in concepts) == PAPER_CONCEPTS and len(results["folds"]) == len(PAPER_TABLE_II)
    lines = [
        *_header(results),
        "",
        "## Table II: number of HMM prototypes per concept (this run / paper)",
        "",
        "Concepts are named as in the paper, with the effect that names them on the bus, in results.json "
        "and in the recording in brackets.",
        "",
        "| Experiment | " + " | ".join(concept_label(c, effect_of[c]) for c in concepts) + " | Sum |",
        "|---" * (len(concepts) + 2) + "|",
    ]
    for k, fold in enumerate(results["folds"]):
        ours = [fold["prototypes_per_concept"][c] for c in concepts]
        paper = PAPER_TABLE_II[k] if comparable else None
        cells = [f"{n} / {paper[i]}" if paper else str(n) for i, n in enumerate(ours)]
        total = f"{sum(ours)} / {sum(paper)}" if paper else str(sum(ours))
        lines.append(f"| {k + 1} | " + " | ".join(cells) + f" | {total} |")
    lines += [
        "",
        "## Table III: statistics over the folds",
        "",
        "| | Accuracy mean % | Accuracy std % | WM mean | WM std | LTM mean | LTM std |",
        "|---|---|---|---|---|---|---|",
        "| this run | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} |".format(
            100 * results["accuracy_mean"], 100 * results["accuracy_std"], results["wm_mean"],
            results["wm_std"], results["ltm_mean"], results["ltm_std"],
        ),
        "| paper | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} |".format(
            *PAPER_TABLE_III["accuracy"], *PAPER_TABLE_III["wm"], *PAPER_TABLE_III["ltm"]
        ),
        "",
        "## Learning curve and proto-symbol space",
        "",
        "Scores stay at +1 after demonstration "
        + ", ".join(str(f["converged_after"]) for f in results["folds"])
        + f" (per fold). Fig. 4 draws the {folds_text(len(results['folds']))} as a trailing mean of "
        f"{SMOOTHING_WINDOW} demonstrations, which reaches +1 only {SMOOTHING_WINDOW} demonstrations after "
        "the last -1 (the dashed line marks the last -1). ![Fig. 4](fig4_scores.png)",
        "",
        f"Classical MDS of the last fold's prototypes: fit {_fmt(results['mds_fit']['fit'])} with "
        f"{results['mds_fit']['dimensions']} positive axes shown, "
        f"{results['mds_fit']['negative_eigenvalues']} negative eigenvalues dropped. "
        "![Fig. 5](fig5_protosymbols.png)",
        "",
        *baselines_table(results),
    ]
    path.write_text("\n".join(lines), encoding="utf-8")


def _seeds(results: dict) -> str:
    seeds = results.get("seeds", [results["seed"]])
    return ", ".join(str(s) for s in seeds) if len(seeds) > 1 else str(seeds[0])


#: Baselines table: (column header, key prefix, format of mean and std).
BASELINE_COLUMNS = (
    ("accuracy %", "accuracy", lambda v: f"{100 * v:.2f}"),
    ("models kept (WM + LTM)", "models_kept", lambda v: f"{v:.1f}"),
    ("models consulted per recognition", "models_consulted", lambda v: f"{v:.1f}"),
    ("recognition ms", "recognition_ms", lambda v: f"{v:.2f}"),
    ("scores stay +1 after", "converged_after", lambda v: f"{v:.1f}"),
    ("saved memory kB", "memory_bytes", lambda v: f"{v / 1000:.0f}"),
)


def baselines_table(results: dict) -> list[str]:
    """Markdown lines: this configuration's columns, then each baseline's (mean +- std over folds)."""
    if "baselines" not in results:
        return []
    rows = [("this configuration", results)] + list(results["baselines"].items())
    lines = [
        "## Baselines: the same folds, the same order",
        "",
        "| | " + " | ".join(header for header, _, _ in BASELINE_COLUMNS) + " |",
        "|---" * (len(BASELINE_COLUMNS) + 1) + "|",
    ]
    for name, stats in rows:
        cells = [
            f"{fmt(stats[key + '_mean'])} +- {fmt(stats[key + '_std'])}" if key + "_mean" in stats else "n/a"
            for _, key, fmt in BASELINE_COLUMNS
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines + [""]
