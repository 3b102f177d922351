"""Learners that tell the paper's mechanisms apart, scored exactly like the concept memory.

The paper's claim is that consolidating exemplars into prototypes keeps memory small while
recognition stays right. Three baselines make that measurable on the same folds:

- ``no_consolidation``: every demonstration stays an exemplar HMM (the concept memory with
  Num_th out of reach), recall by the most probable one: remembering instead of abstracting.
- ``hmm_per_concept``: one HMM per concept (effect), retrained by multi-sequence Baum-Welch on
  all its demonstrations: abstraction without perceptual variants (a concept's several actions
  share one model).
- ``dtw_1nn``: the effect of the DTW-nearest training demonstration on the joint angles: no
  model at all.

The baselines are fixed references: their HMMs are those of ``REFERENCE_PARAMS``, every field
pinned, never the run's parameters nor MemoryParams' defaults, so a retuned memory is measured
against the same learners as before. Every learner is scored by :func:`evaluate`: each training
demonstration is recognised before it is learned (the +1/-1 score), then the held-out fold is
classified. All of it is pure and deterministic: the only randomness is the concept memory's
own seeded sampling.
"""

from __future__ import annotations

import io
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

from cil.agents.memory import _storage
from cil.agents.memory._forward import ModelBank
from cil.agents.memory._state import Element, MemoryState
from cil.agents.memory._train import fit_hmm
from cil.agents.memory.memory import ConceptMemory
from cil.agents.memory.params import MemoryParams
from cil.evaluation.folds import convergence_index
from cil.experiment import BASELINE_NAMES
from cil.signals.dtw import dtw_distances

#: Num_th that no concept reaches: the memory never consolidates.
NEVER = 10**9
#: The baselines' HMMs and recall, every field pinned: the values docs/results.md's baselines
#: were measured with (10-state left-to-right diagonal HMMs, floor 0.03, 5 Baum-Welch iterations),
#: with Num_th out of reach and recall over every exemplar. Fields that only consolidation reads
#: (K_cutoff, ll_min, eq. 8 sampling, merging) never act here but are pinned all the same.
REFERENCE_PARAMS = MemoryParams.pinned(
    n_states=10,
    frames_per_state=None,
    k_cutoff=0.5,
    num_th=NEVER,
    min_exemplars_with_prototype=1,
    min_exemplars_alone=3,
    topology="left_to_right",
    covariance_type="diag",
    covar_floor="input_units",
    min_covar=0.03,
    n_iter=5,
    tol=1e-2,
    ll_min_mode="per_frame",
    max_members=NEVER,
    distance_samples=3,
    distance_length=None,
    merge_tolerance=None,
    join_tolerance=None,  # unused: nothing consolidates
    recall_scope="concept",
    recall_end="any_state",
    recall_weights="none",
    dispute_tolerance=0.25,  # unused: recall is over every exemplar
    generation_smoothing=0.5,
)


class Learner(Protocol):
    """What :func:`evaluate` needs of a recogniser that learns one demonstration at a time."""

    def recognize(self, x: np.ndarray) -> str | None: ...
    def learn(self, x: np.ndarray, effect: str) -> None: ...
    def models_kept(self) -> int: ...
    def models_consulted(self) -> int: ...
    def saved_bytes(self) -> int: ...


class MemoryLearner:
    """The concept memory itself (any MemoryParams): the configuration under test."""

    def __init__(self, params: MemoryParams, seed: int) -> None:
        self.memory = ConceptMemory(params, seed=seed)

    def recognize(self, x: np.ndarray) -> str | None:
        return self.memory.recognize(x).effect

    def learn(self, x: np.ndarray, effect: str) -> None:
        self.memory.observe(x, effect)

    def models_kept(self) -> int:
        return self.memory.wm_size + self.memory.ltm_size

    def models_consulted(self) -> int:
        return len(self.memory.recall_candidates)

    def saved_bytes(self) -> int:
        with tempfile.TemporaryDirectory() as folder:
            return self.memory.save(Path(folder) / "memory.npz").stat().st_size


def no_consolidation(seed: int) -> MemoryLearner:
    """The memory with the reference HMMs, every demonstration an exemplar, recall over all of them."""
    return MemoryLearner(REFERENCE_PARAMS, seed)


class HmmPerConcept:
    """One HMM per effect (the reference HMM), retrained on all of its demonstrations whenever one arrives."""

    def __init__(self, seed: int) -> None:
        self.params = REFERENCE_PARAMS
        self.seed = seed
        self.members: dict[str, tuple[np.ndarray, ...]] = {}
        self.models: dict[str, object] = {}
        self._bank: tuple[tuple[str, ...], ModelBank] | None = None

    def recognize(self, x: np.ndarray) -> str | None:
        if not self.models:
            return None
        if self._bank is None:
            self._bank = (tuple(self.models), ModelBank.stack(list(self.models.values())))
        effects, bank = self._bank
        return effects[int(np.argmax(bank.log_likelihood(np.asarray(x, dtype=float))))]

    def learn(self, x: np.ndarray, effect: str) -> None:
        self.members[effect] = self.members.get(effect, ()) + (np.asarray(x, dtype=float),)
        self.models[effect] = fit_hmm(self.members[effect], self.params)
        self._bank = None

    def models_kept(self) -> int:
        return len(self.models)

    def models_consulted(self) -> int:
        return len(self.models)

    def saved_bytes(self) -> int:
        """Size of the same file format as the memory's: one LTM element per concept."""
        elements = []
        for i, (effect, model) in enumerate(self.models.items()):
            members = self.members[effect]
            lls = ModelBank.stack([model]).log_likelihoods(members)[:, 0]
            ll_min = min(float(ll) / len(m) for ll, m in zip(lls, members))
            elements.append(Element(i, effect, model, members, ll_min, len(members)))
        dims = next(iter(self.members.values()))[0].shape[1] if self.members else None
        state = MemoryState(self.params, self.seed, tuple(self.models), (), tuple(elements), len(elements), dims)
        with tempfile.TemporaryDirectory() as folder:
            return _storage.write(Path(folder) / "memory.npz", state).stat().st_size


class DtwNearest:
    """The effect of the DTW-nearest stored demonstration (joint angles, tempo-invariant)."""

    def __init__(self, seed: int) -> None:
        """``seed`` only for BASELINES' common signature: nearest-neighbour search draws nothing."""
        self.sequences: list[np.ndarray] = []
        self.effects: list[str] = []

    def recognize(self, x: np.ndarray) -> str | None:
        if not self.sequences:
            return None
        return self.effects[int(np.argmin(dtw_distances(np.asarray(x, dtype=float), self.sequences)))]

    def learn(self, x: np.ndarray, effect: str) -> None:
        self.sequences.append(np.asarray(x, dtype=float))
        self.effects.append(effect)

    def models_kept(self) -> int:
        return len(self.sequences)

    def models_consulted(self) -> int:
        return len(self.sequences)

    def saved_bytes(self) -> int:
        """The stored demonstrations and their effects as one .npz, uncompressed like the memory's file."""
        buffer = io.BytesIO()
        arrays = {f"s{i}": s for i, s in enumerate(self.sequences)}
        np.savez(buffer, effects=np.array(self.effects), **arrays)
        return buffer.getbuffer().nbytes


#: Every baseline by its name in results.json: seed -> a fresh learner.
BASELINES: dict[str, Callable[[int], Learner]] = dict(zip(BASELINE_NAMES, (no_consolidation, HmmPerConcept, DtwNearest)))


def evaluate(learner: Learner, train: Sequence[tuple[np.ndarray, str]], test: Sequence[tuple[np.ndarray, str]]) -> dict:
    """Score each training demonstration before learning it, then classify ``test``.

    Returns the columns every configuration and baseline reports: accuracy, models kept,
    models consulted per recognition, recognition ms (mean over the test fold), the
    demonstration after which scores stay +1, the bytes of the saved memory, and the scores.
    """
    scores = []
    for x, effect in train:
        scores.append(1 if learner.recognize(x) == effect else -1)
        learner.learn(x, effect)
    correct, elapsed = 0, 0.0
    for x, effect in test:
        started = time.perf_counter()
        correct += learner.recognize(x) == effect
        elapsed += time.perf_counter() - started
    return {
        "accuracy": correct / len(test) if test else float("nan"),
        "models_kept": learner.models_kept(),
        "models_consulted": learner.models_consulted(),
        "recognition_ms": 1000 * elapsed / len(test) if test else float("nan"),
        "converged_after": convergence_index(scores),
        "memory_bytes": learner.saved_bytes(),
        "scores": scores,
    }


def run_baselines(
    names: Sequence[str], seed: int, train: Sequence[tuple[np.ndarray, str]], test: Sequence[tuple[np.ndarray, str]],
) -> dict[str, dict]:
    """Each named baseline on one fold's train/test split, by name."""
    unknown = [n for n in names if n not in BASELINES]
    if unknown:
        raise ValueError(f"unknown baseline(s) {unknown}; known: {sorted(BASELINES)}")
    return {name: evaluate(BASELINES[name](seed), train, test) for name in names}
