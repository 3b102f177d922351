"""Conditions where prototypes and remembering might differ: fewer, sloppier or mislabelled demonstrations.

The paper's own data cannot tell its prototype mechanism from keeping every demonstration
(both reach 100 %). This grid changes one thing at a time, on the same protocol (k-fold, the
seeded learning order) and for every configuration and baseline at once:

- ``demos_per_action``: only the first n training demonstrations of each action are learned
  (3, 5, 8, 12; 12 is all of a 15-per-action 5-fold split);
- ``variation``: the teacher's variation scaled x1, x1.5, x2 for training and test alike;
- ``test_variation``: training at x1, the held-out demonstrations recorded at x1, x1.5, x2;
- ``wrong_reactions``: the third agent reacts wrongly to 0, 5, 10, 20 % of the training
  demonstrations, as the live responder's ``error_rate`` does: half of the faults show no
  reaction (the demonstration is not learned), half show another concept's reaction (it is
  learned under that effect). Test labels are the true ones.

Results: ``conditions.json`` (per condition, per line: accuracy and models kept, mean and std
over seeds x folds) and ``fig_conditions.png``.
"""

from __future__ import annotations

import json
import multiprocessing
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cil.agents.memory.params import PRESETS
from cil.behaviours.dataset import DemoDataset
from cil.behaviours.protocol import fold_plan
from cil.experiment.baselines import BASELINES, MemoryLearner, evaluate, run_baselines

#: The grid as the issue asks for it: condition -> values.
GRID: dict[str, tuple[float, ...]] = {
    "demos_per_action": (3, 5, 8, 12),
    "variation": (1.0, 1.5, 2.0),
    "test_variation": (1.0, 1.5, 2.0),
    "wrong_reactions": (0.0, 0.05, 0.10, 0.20),
}
CONFIGURATIONS = ("paper", "default", "joint_angles")
#: The configurations issue 22's rule is checked for (each against every other line).
RULED = ("default", "joint_angles")
#: Share of wrong reactions that are missing ones (agents.responder ReactionErrors.missing_share).
MISSING_SHARE = 0.5


@dataclass(frozen=True)
class Cell:
    """One point of the grid: which dataset trains, which tests, how many and how reliable."""

    train_scale: float = 1.0
    test_scale: float = 1.0
    per_action: int | None = None  # None: every training demonstration
    error_rate: float = 0.0


def cell_of(condition: str, value: float) -> Cell:
    """The cell a condition's value stands for (others at the paper's setting)."""
    if condition == "demos_per_action":
        return Cell(per_action=int(value))
    if condition == "variation":
        return Cell(train_scale=value, test_scale=value)
    if condition == "test_variation":
        return Cell(test_scale=value)
    if condition == "wrong_reactions":
        return Cell(error_rate=value)
    raise ValueError(f"unknown condition {condition!r}; known: {sorted(GRID)}")


def first_per_action(order: Sequence[int], actions: Sequence[str], n: int) -> list[int]:
    """The learning order kept to the first ``n`` demonstrations of each action."""
    seen: dict[str, int] = {}
    kept = []
    for i in order:
        seen[actions[i]] = seen.get(actions[i], 0) + 1
        if seen[actions[i]] <= n:
            kept.append(i)
    return kept


def react(effects: Sequence[str], error_rate: float, rng: np.random.Generator) -> list[str | None]:
    """The third agent's reactions: the true effect, or with ``error_rate`` none / another effect."""
    choices = list(dict.fromkeys(effects))
    out: list[str | None] = []
    for effect in effects:
        if error_rate == 0.0 or rng.random() >= error_rate:
            out.append(effect)
        elif rng.random() < MISSING_SHARE:
            out.append(None)
        else:
            others = [c for c in choices if c != effect]
            out.append(others[int(rng.integers(len(others)))])
    return out


def cell_folds(cell: Cell, datasets: Mapping[float, DemoDataset], folds: int, seed: int) -> list[tuple[list, list]]:
    """(train, test) of every fold of one seed for this cell."""
    train_set, test_set = datasets[cell.train_scale], datasets[cell.test_scale]
    out = []
    for k, plan in enumerate(fold_plan(train_set.action, folds, seed)):
        order = plan.train_order
        if cell.per_action is not None:
            order = first_per_action(order, train_set.action, cell.per_action)
        rng = np.random.default_rng([seed, k, 3000])
        labels = react([train_set.effect[i] for i in order], cell.error_rate, rng)
        train = [(train_set.sequences[i], label) for i, label in zip(order, labels) if label is not None]
        test = [(test_set.sequences[i], test_set.effect[i]) for i in plan.test]
        out.append((train, test))
    return out


def evaluate_cell_fold(train: list, test: list, seed: int, configurations: Sequence[str], baselines: Sequence[str]) -> dict:
    """Every configuration and baseline on one fold: name -> {accuracy, models_kept}."""
    out = {}
    for name in configurations:
        columns = evaluate(MemoryLearner(PRESETS[name](), seed), train, test)
        out[name] = {"accuracy": columns["accuracy"], "models_kept": columns["models_kept"]}
    for name, columns in run_baselines(baselines, seed, train, test).items():
        out[name] = {"accuracy": columns["accuracy"], "models_kept": columns["models_kept"]}
    return out


def run_conditions(
    datasets: Mapping[int, Mapping[float, DemoDataset]],
    folds: int,
    *,
    out_dir: Path,
    grid: Mapping[str, Sequence[float]] = GRID,
    configurations: Sequence[str] = CONFIGURATIONS,
    baselines: Sequence[str] = tuple(BASELINES),
    workers: int = 1,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """The grid over ``datasets[seed][variation scale]``; writes conditions.json and fig_conditions.png.

    Cells that are the same experiment (x1 variation, all demonstrations, no errors) run once.
    """
    cells = list(dict.fromkeys(cell_of(c, v) for c, values in grid.items() for v in values))
    jobs = [
        (cell, seed, k, train, test)
        for cell in cells
        for seed, by_scale in datasets.items()
        for k, (train, test) in enumerate(cell_folds(cell, by_scale, folds, seed))
    ]
    results: dict[Cell, list[dict]] = {cell: [] for cell in cells}

    def done(n: int, cell: Cell, outcome: dict) -> None:
        results[cell].append(outcome)
        if progress is not None:
            accuracy = ", ".join(f"{name} {100 * r['accuracy']:.0f}%" for name, r in outcome.items())
            progress(f"[{n}/{len(jobs)}] {cell}: {accuracy}")

    if workers <= 1:
        for n, (cell, seed, _, train, test) in enumerate(jobs, 1):
            done(n, cell, evaluate_cell_fold(train, test, seed, configurations, baselines))
    else:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            futures = [pool.submit(evaluate_cell_fold, train, test, seed, configurations, baselines)
                       for _, seed, _, train, test in jobs]
            for n, (job, future) in enumerate(zip(jobs, futures), 1):
                done(n, job[0], future.result())

    lines = list(configurations) + list(baselines)
    summary = {
        "seeds": list(datasets),
        "folds": folds,
        "lines": lines,
        "conditions": {
            condition: {"values": list(values), **{name: _line(name, [results[cell_of(condition, v)] for v in values])
                                                   for name in lines}}
            for condition, values in grid.items()
        },
    }
    if len(lines) > 1:
        summary["rules"] = {name: rule_check(summary, name) for name in RULED if name in lines}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "conditions.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    plot_conditions(summary, out_dir / "fig_conditions.png")
    return summary


#: Issue 22's rule: in every cell the defaults are at most this many points behind the best other line...
RULE_POINTS = 2.0
#: ...and with 12 demonstrations per action they keep at most this share of no_consolidation's models.
RULE_MODEL_SHARE = 0.25


def rule_check(summary: dict, target: str = "default") -> dict:
    """Per cell: ``target``'s accuracy, the best other line's, and whether it is within RULE_POINTS of it.

    The model rule compares models kept at 12 demonstrations per action with ``no_consolidation``'s,
    when both are in the grid. Computed from the summary itself, so a rerun of the grid re-checks it.
    """
    cells = []
    for condition, data in summary["conditions"].items():
        for k, value in enumerate(data["values"]):
            others = {name: data[name]["accuracy_mean"][k] for name in summary["lines"] if name != target}
            best = max(others, key=others.get)
            accuracy = data[target]["accuracy_mean"][k]
            cells.append({"condition": condition, "value": value, "accuracy": accuracy, "best": best,
                          "best_accuracy": others[best], "behind_points": 100 * (others[best] - accuracy),
                          "met": 100 * (others[best] - accuracy) <= RULE_POINTS})
    out: dict = {"points": RULE_POINTS, "cells": cells, "cells_met": sum(c["met"] for c in cells)}
    per_action = summary["conditions"].get("demos_per_action")
    if per_action and 12 in per_action["values"] and "no_consolidation" in per_action:
        k = per_action["values"].index(12)
        kept, reference = per_action[target]["models_kept_mean"][k], per_action["no_consolidation"]["models_kept_mean"][k]
        out["models"] = {"kept": kept, "no_consolidation": reference, "share": kept / reference,
                         "met": kept <= RULE_MODEL_SHARE * reference}
    return out


def _line(name: str, outcomes_per_value: list[list[dict]]) -> dict:
    """Mean and std over seeds x folds of accuracy and models kept, per value of the condition."""
    def stats(column: str, fn: Callable) -> list[float]:
        return [float(fn([o[name][column] for o in outcomes])) for outcomes in outcomes_per_value]

    return {
        "accuracy_mean": stats("accuracy", np.mean),
        "accuracy_std": stats("accuracy", np.std),
        "models_kept_mean": stats("models_kept", np.mean),
        "models_kept_std": stats("models_kept", np.std),
    }


#: Axis labels of the conditions.
LABELS = {
    "demos_per_action": "training demonstrations per action",
    "variation": "teacher's variation (x, training and test)",
    "test_variation": "test variation (x, training at x1)",
    "wrong_reactions": "wrong reactions of the third agent (share)",
}


def plot_conditions(summary: dict, path: Path) -> None:
    """Accuracy (top) and models kept (bottom) against each condition, one line per configuration/baseline."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conditions = summary["conditions"]
    fig, axes = plt.subplots(2, len(conditions), figsize=(4 * len(conditions), 6.5), squeeze=False)
    for col, (condition, data) in enumerate(conditions.items()):
        for i, name in enumerate(summary["lines"]):
            style = {"color": plt.cm.tab10(i), "marker": "o", "label": name}
            axes[0, col].errorbar(data["values"], 100 * np.array(data[name]["accuracy_mean"]),
                                  yerr=100 * np.array(data[name]["accuracy_std"]), capsize=2, **style)
            axes[1, col].plot(data["values"], data[name]["models_kept_mean"], **style)
        axes[0, col].set(title=LABELS.get(condition, condition), ylabel="test accuracy %" if col == 0 else None)
        axes[1, col].set(xlabel=LABELS.get(condition, condition), ylabel="models kept (WM + LTM)" if col == 0 else None,
                         yscale="log")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Conditions: seeds {', '.join(map(str, summary['seeds']))} x {summary['folds']} folds")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
