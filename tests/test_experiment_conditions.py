"""The conditions grid on a tiny dataset: every line and value present, each condition doing what it says."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cil.behaviours.gestures import VARIATION_RANGES
from cil.experiment.conditions import GRID, Cell, cell_folds, first_per_action, react, rule_check, run_conditions
from cil.experiment.synthetic import synthetic_dataset
from cil.sim.recording import record_dataset

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
TINY_GRID = {"demos_per_action": (1, 2), "wrong_reactions": (0.0, 0.5)}


def test_the_grid_is_the_issues() -> None:
    assert GRID == {"demos_per_action": (3, 5, 8, 12), "variation": (1.0, 1.5, 2.0),
                    "test_variation": (1.0, 1.5, 2.0), "wrong_reactions": (0.0, 0.05, 0.10, 0.20)}


def test_wrong_reactions_are_missing_or_another_effect_at_the_rate_asked() -> None:
    effects = ["a", "b", "c", "d"] * 500
    assert react(effects, 0.0, np.random.default_rng(0)) == effects
    reacted = react(effects, 0.2, np.random.default_rng(0))
    wrong = [r for r, e in zip(reacted, effects) if r != e]
    assert len(wrong) / len(effects) == pytest.approx(0.2, abs=0.03)
    assert sum(r is None for r in wrong) / len(wrong) == pytest.approx(0.5, abs=0.08)
    assert set(reacted) - {None} <= set(effects)
    assert reacted == react(effects, 0.2, np.random.default_rng(0))  # seeded


def test_fewer_demonstrations_keep_the_learning_order() -> None:
    actions = ["x", "y", "x", "x", "y", "y", "x"]
    assert first_per_action([0, 1, 2, 3, 4, 5, 6], actions, 2) == [0, 1, 2, 4]
    assert first_per_action([6, 5, 4, 3, 2, 1, 0], actions, 1) == [6, 5]


def test_test_variation_changes_only_the_held_out_demonstrations() -> None:
    calm, wild = synthetic_dataset(per_action=3, seed=0), synthetic_dataset(per_action=3, seed=1)
    (train, test), = cell_folds(Cell(test_scale=1.5), {1.0: calm, 1.5: wild}, 3, 0)[:1]
    (train_1, test_1), = cell_folds(Cell(), {1.0: calm, 1.5: wild}, 3, 0)[:1]
    assert all(a[0] is b[0] for a, b in zip(train, train_1))
    assert all(a[0] is not b[0] and a[1] == b[1] for a, b in zip(test, test_1))


def test_variation_scale_widens_the_teachers_variation() -> None:
    assert VARIATION_RANGES.scaled(1.0) == VARIATION_RANGES
    wide = VARIATION_RANGES.scaled(2.0)
    assert wide.duration == 2 * VARIATION_RANGES.duration and wide.tremor_m == 2 * VARIATION_RANGES.tremor_m
    assert wide.tremor_hz == VARIATION_RANGES.tremor_hz
    # no variation at all: both repetitions of each action are the nominal gesture, bit for bit
    # (at x1 every draw differs: tests/test_sim_recording.py)
    still = record_dataset(per_action=2, seed=0, variation_scale=0.0)
    n = len(still.sequences) // 2  # round-robin: the second repetition starts at n
    assert all(np.array_equal(still.sequences[i], still.sequences[i + n]) for i in range(n))


@pytest.mark.slow
def test_rule_check_names_the_cells_behind_the_best_line_and_the_model_share() -> None:
    def line(accuracy, kept):
        return {"accuracy_mean": accuracy, "models_kept_mean": kept}

    summary = {"lines": ["default", "paper", "no_consolidation"], "conditions": {
        "demos_per_action": {"values": [3, 12], "default": line([0.99, 1.0], [19, 20]),
                             "paper": line([0.58, 1.0], [19, 21]), "no_consolidation": line([0.995, 1.0], [27, 108])},
        "wrong_reactions": {"values": [0.2], "default": line([0.95], [19]), "paper": line([0.985], [18]),
                            "no_consolidation": line([0.86], [98])}}}
    rule = rule_check(summary)
    assert rule["cells_met"] == 2 and len(rule["cells"]) == 3
    (behind,) = [c for c in rule["cells"] if not c["met"]]
    assert (behind["condition"], behind["value"], behind["best"]) == ("wrong_reactions", 0.2, "paper")
    assert behind["behind_points"] == pytest.approx(3.5)
    assert rule["models"] == {"kept": 20, "no_consolidation": 108, "share": 20 / 108, "met": True}


def test_conditions_run_writes_json_and_figure_with_every_line(tmp_path: Path) -> None:
    datasets = {0: {1.0: synthetic_dataset(per_action=3, seed=0)}}
    summary = run_conditions(datasets, 3, out_dir=tmp_path, grid=TINY_GRID, configurations=("default", "joint_angles"),
                             baselines=("no_consolidation", "hmm_per_concept"))  # 4 distinct cells x 3 folds
    on_disk = json.loads((tmp_path / "conditions.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    assert (tmp_path / "fig_conditions.png").read_bytes()[:8] == PNG_MAGIC
    assert on_disk["lines"] == ["default", "joint_angles", "no_consolidation", "hmm_per_concept"]
    for condition, values in TINY_GRID.items():
        data = on_disk["conditions"][condition]
        assert data["values"] == list(values)
        for name in on_disk["lines"]:
            assert len(data[name]["accuracy_mean"]) == len(values)
            assert all(0.0 <= a <= 1.0 for a in data[name]["accuracy_mean"])
    kept = on_disk["conditions"]["demos_per_action"]["no_consolidation"]["models_kept_mean"]
    assert kept == [9, 18]  # one and two demonstrations of each of 9 actions, each an exemplar
    assert on_disk["conditions"]["demos_per_action"]["hmm_per_concept"]["models_kept_mean"] == [5, 5]
    assert on_disk["rules"] == {name: rule_check(on_disk, name) for name in ("default", "joint_angles")}
    assert len(on_disk["rules"]["joint_angles"]["cells"]) == sum(map(len, TINY_GRID.values()))
    assert {c["best"] for c in on_disk["rules"]["joint_angles"]["cells"]} <= {"default", "no_consolidation",
                                                                              "hmm_per_concept"}
    dropped = on_disk["conditions"]["wrong_reactions"]["no_consolidation"]["models_kept_mean"]
    assert dropped[1] < dropped[0] == 18  # missing reactions: those demonstrations are not learned
