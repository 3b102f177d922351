"""Turn one live episode's bus traffic into the offline experiment's per-fold result.

Pure and light (no plotting library: the evaluator and the fleet coordinator import it with their
classes): given the teacher's ground truth (demo id -> action), the memory's scores in the order it
published them, and its episode report, compute what ``cil experiment`` computes for a fold:
the +1/-1 score curve against the *true* effect, test accuracy, WM/LTM sizes, prototypes per
concept, and the per-concept regeneration outcome.
"""

from __future__ import annotations

from cil.behaviours.lesson import Lesson
from cil.messages import EpisodeReport, EvalLabel, RecognitionScore


def convergence_index(scores: list[int]) -> int:
    """How many demonstrations it took until every later score is +1 (0: never wrong)."""
    wrong = [i for i, s in enumerate(scores) if s != 1]
    return wrong[-1] + 1 if wrong else 0


def fold_result(index: int, labels: dict[str, EvalLabel], scores: list[RecognitionScore], report: EpisodeReport,
                table: Lesson) -> dict:
    train, test = [], []
    for score in scores:
        label = labels.get(score.demo_id)
        if label is None:
            continue  # a demonstration no teacher labelled (e.g. an attached one): not evaluated
        correct = score.predicted == table.effect_of(label.action)
        (train if label.split == "train" else test).append(correct)
    curve = [1 if correct else -1 for correct in train]
    per_effect = report.prototypes_per_effect
    concept_of = {entry.effect: entry.name for entry in table.concept}
    regeneration = {concept_of[r.effect]: {  # by concept, and the concept whose effect it produced
        "produced": concept_of.get(r.produced, r.produced), "success": r.success, "command_id": r.command_id}
        for r in report.regeneration}
    return {
        "fold": index,
        "episode": report.episode,
        "accuracy": sum(test) / len(test) if test else float("nan"),
        "n_test": len(test),
        "wm_size": report.wm_size,
        "ltm_size": report.ltm_size,
        "prototypes_per_concept": {e.name: per_effect.get(e.effect, 0) for e in table.concept},
        "scores": curve,
        "converged_after": convergence_index(curve),
        "prototype_effects": list(report.prototype_effects),
        "prototype_distances": report.prototype_distances.to_numpy().tolist(),
        "regeneration": regeneration,
    }
