"""The default memory carries no unit of the data: rescaling a dimension changes no decision.

A variance floor relative to the variance the memory has seen (``covar_floor =
"seen_variance"``) and thresholds in differences of log-likelihood make every choice of
learning and recall invariant to an affine change of each dimension's units; a state count
that follows the members' length (``frames_per_state``) gives a long sequence the states
its shape needs.
"""

from __future__ import annotations

import numpy as np
import pytest

from cil.agents.memory import ConceptMemory
from cil.agents.memory._train import fit_hmm, state_count
from cil.agents.memory.params import MemoryParams
from cil.experiment.synthetic import gesture

#: Two concepts, two actions each: enough to consolidate, absorb and recall across concepts.
ACTIONS = {"angry": ("strike_right", "hit_head"), "happy": ("heart_sign", "air_kiss")}
SCALE_FREE = MemoryParams(covar_floor="seen_variance", min_covar=0.03, frames_per_state=8.0)


def _lesson(seed: int) -> tuple[list[tuple[np.ndarray, str]], list[tuple[np.ndarray, str]]]:
    rng = np.random.default_rng(seed)
    pairs = [(gesture(a, rng), effect) for _ in range(6) for effect, actions in ACTIONS.items() for a in actions]
    return pairs[:20], pairs[20:]


def _run(params: MemoryParams, transform) -> tuple[list[str], tuple[int, int], list[str | None], list[float]]:
    train, test = _lesson(3)
    memory = ConceptMemory(params, seed=5)
    kinds = [memory.observe(transform(x), effect).outcome for x, effect in train]
    recalled = [memory.recognize(transform(x)) for x, _ in test]
    return kinds, (memory.wm_size, memory.ltm_size), [r.effect for r in recalled], [r.log_likelihood for r in recalled]


def test_rescaled_and_shifted_dimensions_change_no_decision() -> None:
    """Joint angles in millidegrees with offsets: every learning step and recognition is the same."""
    scale, shift = np.array([1e3 * 180 / np.pi, 0.02, 57.3, 4e4]), np.array([-50.0, 3.0, 0.0, 1e5])
    kinds, sizes, effects, lls = _run(SCALE_FREE, lambda x: x)
    kinds_u, sizes_u, effects_u, lls_u = _run(SCALE_FREE, lambda x: x * scale + shift)
    assert "absorbed" in kinds and sizes[1] >= 1  # the lesson consolidates and absorbs
    assert (kinds_u, sizes_u, effects_u) == (kinds, sizes, effects)
    assert effects == [e for _, e in _lesson(3)[1]]
    # Log-likelihoods shift by the Jacobian of the change of units, -T * sum(log scale), nothing else.
    lengths = np.array([len(x) for x, _ in _lesson(3)[1]])
    np.testing.assert_allclose(np.array(lls_u) - lls, -lengths * np.log(scale).sum(), rtol=1e-6)


def test_spherical_states_carry_no_unit_that_every_dimension_shares() -> None:
    """One variance per state compares the dimensions in their common unit (joint angles in
    radians or millidegrees), so only a change of that unit, the same for all, and shifts change
    no decision; a dimension rescaled alone would weigh differently (docs/memory.md)."""
    params = SCALE_FREE.model_copy(update={"covariance_type": "spherical"})
    scale, shift = 1e3 * 180 / np.pi, np.array([-50.0, 3.0, 0.0, 1e5])
    kinds, sizes, effects, lls = _run(params, lambda x: x)
    kinds_u, sizes_u, effects_u, lls_u = _run(params, lambda x: x * scale + shift)
    assert "absorbed" in kinds and sizes[1] >= 1
    assert (kinds_u, sizes_u, effects_u) == (kinds, sizes, effects)
    assert effects == [e for _, e in _lesson(3)[1]]
    lengths = np.array([len(x) for x, _ in _lesson(3)[1]])
    np.testing.assert_allclose(np.array(lls_u) - lls, -lengths * 4 * np.log(scale), rtol=1e-6)


def test_a_floor_in_input_units_is_not_scale_free() -> None:
    """The paper preset's floor (0.03 rad^2) means nothing in millidegrees: the lesson learns differently."""
    params = MemoryParams(covar_floor="input_units", frames_per_state=8.0)
    assert _run(params, lambda x: x)[:2] != _run(params, lambda x: x * 1e3)[:2]


def test_state_count_follows_the_members_length() -> None:
    rng = np.random.default_rng(0)
    seqs = [rng.normal(size=(n, 2)) for n in (90, 110)]
    assert state_count(seqs, MemoryParams(frames_per_state=5.0)) == 20
    assert state_count(seqs, MemoryParams(n_states=10, frames_per_state=None)) == 10
    assert state_count([rng.normal(size=(3, 2))], MemoryParams(frames_per_state=0.5)) == 3  # at most the frames
    assert state_count([rng.normal(size=(2, 2))], MemoryParams(frames_per_state=50.0)) == 1
    assert fit_hmm(seqs, MemoryParams(frames_per_state=5.0)).n_states == 20


@pytest.mark.parametrize("covariance_type", ["diag", "full"])
def test_the_floor_follows_each_dimension(covariance_type: str) -> None:
    """A still dimension gets the floor in its own units, not another dimension's."""
    rng = np.random.default_rng(1)
    x = np.column_stack([np.linspace(0, 1, 60), 1e-3 * rng.normal(size=60)])
    floor = np.array([1e-2, 1e-8])
    model = fit_hmm([x], MemoryParams(n_states=3, covariance_type=covariance_type), floor)
    variances = model.covars.diagonal(axis1=1, axis2=2)
    assert (variances >= floor * (1 - 1e-9)).all()
    assert (variances[:, 1] < 1e-4).all()  # the small dimension is not floored at the large one's floor
