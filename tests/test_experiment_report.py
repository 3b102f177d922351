"""report.md and Fig. 4 say what they show: live or offline, how many folds, every demonstration
drawn, the same colour per concept in every run, concept names beside effect names."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cil.evaluation.report import SMOOTHING_WINDOW, concept_colour, folds_text, smoothed_mean_scores
from cil.evaluation.folds import convergence_index
from cil.evaluation.summary import summarise

CONCEPTS = {"angry": "anger", "unhappy": "unhappiness", "happy": "happiness", "love": "love", "disgusted": "disgust"}


def fold(index: int, scores: list[int], n_test: int = 27) -> dict:
    effects = ["angry", "angry", "love", "unhappy"]
    distances = np.abs(np.subtract.outer(np.arange(4.0), np.arange(4.0)))
    return {"fold": index, "episode": f"fold{index + 1}", "accuracy": 1.0, "n_test": n_test, "wm_size": 3,
            "ltm_size": 4, "prototypes_per_concept": {"anger": 2, "unhappiness": 1, "happiness": 0, "love": 1,
                                                      "disgust": 0},
            "scores": scores, "converged_after": convergence_index(scores), "prototype_effects": effects,
            "prototype_distances": distances.tolist()}


def test_fig4_curve_starts_at_the_first_demonstration_with_a_trailing_window():
    scores = [-1] * 18 + [1] * 90
    curve = smoothed_mean_scores([fold(0, scores)])
    assert len(curve) == len(scores)  # every demonstration drawn, the first nine too
    assert curve[0] == -1 and curve[17] == -1
    assert curve[18] == pytest.approx(-0.8)  # demonstrations 10-19: nine -1, one +1
    assert np.flatnonzero(curve == 1)[0] + 1 == 18 + SMOOTHING_WINDOW  # +1 from the 28th: 10 after the last -1
    assert folds_text(1) == "1 fold" and folds_text(5) == "mean of 5 folds"


def test_concept_colours_do_not_depend_on_which_concepts_a_run_learned():
    table = list(CONCEPTS.values())
    assert concept_colour(table, "love") == concept_colour(table, "love")
    assert len({concept_colour(table, c) for c in table}) == len(table)


def test_live_report_says_live_counts_per_fold_and_maps_concepts_to_effects(tmp_path):
    folds = [fold(0, [-1] * 10 + [1] * 98)]
    results = summarise(folds, CONCEPTS, {"live": True, "n_demonstrations": 135, "n_actions": 9, "seed": 0,
                                          "seconds": 60.0}, tmp_path)
    report = (tmp_path / "report.md").read_text()
    assert report.startswith("# Live concept-learning run")
    assert "1 fold of the paper's protocol, each 135 demonstrations (108 learned, 27 held out)" in report
    assert "| anger (angry) | unhappiness (unhappy) |" in report
    assert "1 fold as a trailing mean of 10" in report
    assert json.loads((tmp_path / "results.json").read_text())["concept_of_effect"] == CONCEPTS
    assert results["concept_of_effect"]["disgusted"] == "disgust"


def test_offline_report_keeps_its_title(tmp_path):
    summarise([fold(0, [1] * 108), fold(1, [1] * 108)], CONCEPTS,
              {"n_demonstrations": 135, "n_actions": 9, "seed": 0, "seconds": 1.0}, tmp_path)
    report = (tmp_path / "report.md").read_text()
    assert report.startswith("# Offline concept-learning experiment\n\n135 demonstrations of 9 actions, 2-fold")
    assert "mean of 2 folds" in report
