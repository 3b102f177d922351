"""Evaluator agent: watches a live run and writes the same results as ``cil experiment``.

It reads the teacher's evaluation key (which the learning side never reads), the memory's
scores and its episode reports (all durable: an evaluator that comes up late, or restarts,
recovers what it missed), and when the expected number of episodes has been reported
writes ``results.json``, ``report.md``, ``fig4_scores.png`` and ``fig5_protosymbols.png`` into
the run folder, with the closed-loop regeneration results added. Then it finishes, which ends
the run when the config marks it ``ends_run``.
"""

from __future__ import annotations

import time
from collections import defaultdict
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from cil.evaluation.folds import fold_result
from cil.evaluation.report import pyplot
from cil.evaluation.summary import summarise
from cil.behaviours.lesson_source import given_lesson_problems, lesson_in_force
from cil.runtime.agent import Agent
from cil.runtime.checks import Problem
from cil.runtime.console import say
from cil.messages import EpisodeReport, EvalLabel, Keys, RecognitionScore


class EvaluatorParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    lesson: Path | None = Field(
        default=None, description="the lesson file, or table1; default: the one the system serves (its lesson "
        "agent), else Table I. A launched system names it once, in its config's [shared]")
    episodes: int = Field(default=1, ge=1, description="episode reports that complete the run")
    seed: int = Field(default=0, description="the run's seed, recorded in results.json")
    progress_every: int = Field(default=27, ge=1, description="print a progress line every this many scores")
    out: Path = Field(default=Path("."), description="results folder; relative: the run folder")


class EvaluatorAgent(Agent):
    Params = EvaluatorParams
    subscribes = (Keys.EVAL_LABELS, Keys.SCORES, Keys.EPISODE_REPORTS)
    calls = (Keys.LESSON,)
    params: EvaluatorParams

    @classmethod
    def check(cls, params: EvaluatorParams) -> list[Problem]:
        return given_lesson_problems(params.lesson)

    async def setup(self) -> None:
        await self.offload(pyplot)  # matplotlib, for the figures at the end: loaded at start-up, off the loop
        self.lesson = await lesson_in_force(self.bus, self.params.lesson, self.log)
        self.out = self.params.out if self.params.out.is_absolute() else Path(self.context.run_dir) / self.params.out
        self.labels: dict[str, EvalLabel] = {}
        #: per episode, demo id -> its first score, in arrival order (a restarted memory may
        #: answer a recovered demonstration again: it counts once)
        self.scores: dict[str, dict[str, RecognitionScore]] = defaultdict(dict)
        self.folds: list[dict] = []
        self.started = time.monotonic()
        self.results: dict | None = None
        self.bus.subscribe(Keys.EVAL_LABELS, self._on_label)
        self.bus.subscribe(Keys.SCORES, self._on_score)
        self.bus.subscribe(Keys.EPISODE_REPORTS, self._on_report)

    async def _on_label(self, label: EvalLabel) -> None:
        self.labels[label.demo_id] = label

    async def _on_score(self, score: RecognitionScore) -> None:
        episode = self.scores[score.episode]
        if score.demo_id in episode:
            return
        episode[score.demo_id] = score
        if len(episode) % self.params.progress_every == 0:  # progress on the console of a long run
            recent = list(episode.values())[-self.params.progress_every:]
            say(f"{score.episode}: {len(episode)} demonstrations, last {len(recent)} recognised "
                f"{sum(s.score == 1 for s in recent)}/{len(recent)}")

    async def _on_report(self, report: EpisodeReport) -> None:
        if any(f["episode"] == report.episode for f in self.folds):
            return  # recovered again from history: counted once
        fold = fold_result(len(self.folds), self.labels, list(self.scores.pop(report.episode, {}).values()), report,
                           self.lesson)
        self.folds.append(fold)
        regen = fold["regeneration"]
        say(f"{report.episode}: accuracy {fold['accuracy']:.1%} on {fold['n_test']} held out, "
            f"WM {fold['wm_size']}, LTM {fold['ltm_size']}, score +1 after {fold['converged_after']}, "
            f"regeneration {sum(r['success'] for r in regen.values())}/{len(regen)} "
            f"(fold {len(self.folds)}/{self.params.episodes})")
        if len(self.folds) >= self.params.episodes:
            self.results = await self.offload(self._write)
            self.stop()

    def _write(self) -> dict:
        regen = [r for f in self.folds for r in f["regeneration"].values()]
        extra = {
            "live": True,
            "n_demonstrations": max(len(f["scores"]) + f["n_test"] for f in self.folds),  # per fold
            "n_actions": len({label.action for label in self.labels.values()}),
            "seed": self.params.seed,
            "seconds": time.monotonic() - self.started,
            "regeneration_success_rate": sum(r["success"] for r in regen) / len(regen) if regen else 0.0,
            "regeneration": [f["regeneration"] for f in self.folds],
        }
        return summarise(self.folds, {e.effect: e.name for e in self.lesson.concept}, extra, self.out)
