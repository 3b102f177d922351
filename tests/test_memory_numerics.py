"""The memory's pure numerics: batched forward vs hmmlearn, training on odd inputs, eqs. 8-10, MDS."""

from __future__ import annotations

import numpy as np
import pytest
from hmmlearn.hmm import GaussianHMM

from cil.agents.memory._cluster import complete_link_clusters, cutoff, qualifies
from cil.agents.memory._distance import pseudo_distances, symmetric
import cil.agents.memory._baum_welch as baum_welch
import cil.agents.memory._forward as forward
from cil.agents.memory._forward import ModelBank
from cil.agents.memory._model import GaussianHmm
from cil.agents.memory._train import fit_hmm, state_count
from cil.evaluation.mds import classical_mds
from cil.agents.memory.params import MemoryParams
from cil.experiment.synthetic import KEYFRAMES, gesture


@pytest.fixture(params=["compiled", "numpy"])
def forward_pass(request, monkeypatch) -> str:
    """Runs a forward test on both passes: the compiled kernel (an install with a C compiler) and
    the numpy pass (the fallback without one)."""
    if request.param == "numpy":
        monkeypatch.setattr(forward, "_kernel", None)
    return request.param


def _hmmlearn_score(model: GaussianHmm, x: np.ndarray) -> float:
    ref = GaussianHMM(n_components=model.n_states, covariance_type="full")
    ref.startprob_, ref.transmat_, ref.means_, ref.covars_ = model.startprob, model.transmat, model.means, model.covars
    return float(ref.score(x))


@pytest.mark.usefixtures("forward_pass")
@pytest.mark.parametrize(
    "params",
    [MemoryParams(), MemoryParams(covariance_type="full"), MemoryParams(topology="ergodic", n_states=4)],
    ids=["left_to_right-diag", "left_to_right-full", "ergodic-diag"],
)
def test_batched_forward_equals_hmmlearn_score(params: MemoryParams) -> None:
    rng = np.random.default_rng(1)
    actions = sorted(KEYFRAMES)
    # Mixed state counts (a 5-frame sequence gives a 5-state model) exercise the padding.
    models = [fit_hmm([gesture(a, rng)], params) for a in actions] + [fit_hmm([gesture(actions[0], rng)[:5]], params)]
    bank = ModelBank.stack(models)
    for x in (gesture(actions[2], rng), gesture(actions[5], rng)[:1], rng.normal(size=(40, 4))):
        batched = bank.log_likelihood(x)
        expected = np.array([_hmmlearn_score(m, x) for m in models])
        np.testing.assert_allclose(batched, expected, rtol=1e-9, atol=1e-6)


def _hmmlearn_last_state_score(model: GaussianHmm, x: np.ndarray) -> float:
    """log alpha_T(last state) of hmmlearn's own log-space forward lattice."""
    from hmmlearn import _hmmc

    ref = GaussianHMM(n_components=model.n_states, covariance_type="full")
    ref.startprob_, ref.transmat_, ref.means_, ref.covars_ = model.startprob, model.transmat, model.means, model.covars
    _, lattice = _hmmc.forward_log(model.startprob, model.transmat, ref._compute_log_likelihood(x))
    return float(lattice[-1, -1])


@pytest.mark.usefixtures("forward_pass")
def test_last_state_ends_score_the_paths_that_reach_each_chains_end() -> None:
    """``last_state_ends`` (recall_end = "last_state") sums alpha_T over each model's last state
    only: hmmlearn's lattice at that state, never above the any-state score; a sequence shorter
    than a chain cannot reach its end (-inf), and ``ending_anywhere`` gives hmmlearn's score back."""
    rng = np.random.default_rng(21)
    actions = sorted(KEYFRAMES)
    models = [fit_hmm([gesture(a, rng)], MemoryParams()) for a in actions[:4]]
    models += [fit_hmm([gesture(actions[4], rng)], MemoryParams(covariance_type="full"))]
    bank = ModelBank.stack(models, last_state_ends=True)
    for x in (gesture(actions[1], rng), gesture(actions[4], rng), gesture(actions[2], rng)[:60]):
        ends = bank.log_likelihood(x)
        np.testing.assert_allclose(ends, [_hmmlearn_last_state_score(m, x) for m in models], rtol=1e-9, atol=1e-6)
        assert (ends <= ModelBank.stack(models).log_likelihood(x) + 1e-9).all()
    short = gesture(actions[0], rng)[:3]
    assert np.isneginf(bank.log_likelihood(short)).all()
    np.testing.assert_allclose(bank.ending_anywhere().log_likelihood(short), [_hmmlearn_score(m, short) for m in models],
                               rtol=1e-9, atol=1e-6)


@pytest.mark.usefixtures("forward_pass")
def test_a_weighted_bank_scores_as_models_with_their_variances_rescaled() -> None:
    """``ModelBank.weighted(c)`` (recall_weights) reads dimension d's variances c_d times wider: the
    same scores as a bank of the models with covariance S C S, S = diag(sqrt(c)), for diagonal
    and full models alike; a factor that is not finite and positive per dimension is refused."""
    rng = np.random.default_rng(5)
    actions = sorted(KEYFRAMES)
    models = [fit_hmm([gesture(a, rng)], MemoryParams()) for a in actions[:3]]
    models += [fit_hmm([gesture(actions[3], rng), gesture(actions[3], rng)], MemoryParams(covariance_type="full"))]
    scale = np.array([0.5, 2.0, 1.3, 0.7])
    root = np.diag(np.sqrt(scale))
    rescaled = [GaussianHmm(m.startprob, m.transmat, m.means, root @ m.covars @ root) for m in models]
    x = gesture(actions[1], rng)
    np.testing.assert_allclose(ModelBank.stack(models, last_state_ends=True).weighted(scale).log_likelihood(x),
                               ModelBank.stack(rescaled, last_state_ends=True).log_likelihood(x), rtol=1e-11)
    bank = ModelBank.stack(models)
    np.testing.assert_array_equal(bank.weighted(np.ones(4)).log_likelihood(x), bank.log_likelihood(x))
    for bad in (np.ones(3), np.array([1.0, 0.0, 1.0, 1.0]), np.array([1.0, np.nan, 1.0, 1.0])):
        with pytest.raises(ValueError, match="variance_scale"):
            bank.weighted(bad)


@pytest.mark.usefixtures("forward_pass")
def test_forward_keeps_paths_far_behind_the_best() -> None:
    """A sequence thousands of nats unlikely must still match hmmlearn's log-space result."""
    rng = np.random.default_rng(2)
    model = fit_hmm([gesture("hit_head", rng)], MemoryParams())
    x = gesture("cut_through", rng)
    assert ModelBank.stack([model]).log_likelihood(x)[0] == pytest.approx(_hmmlearn_score(model, x), rel=1e-9)


@pytest.mark.usefixtures("forward_pass")
def test_forward_matches_hmmlearn_over_thousands_of_frames_of_other_actions() -> None:
    """A recovering path: one that falls far behind the best and later overtakes it must be kept.

    A forward pass that rescales all of a model's states by one factor per frame drops such a
    path once it trails by ~700 nats: hmmlearn's ``implementation="scaling"`` scores this
    sequence -48,102 where log space (its default, and this bank) gets -40,406.
    """
    rng = np.random.default_rng(5)
    model = fit_hmm([gesture("hit_head", rng)], MemoryParams())
    x = np.concatenate([gesture(a, rng) for a in sorted(KEYFRAMES) if a != "hit_head"] * 4)
    assert len(x) > 3000
    expected = _hmmlearn_score(model, x)
    assert expected < -10_000
    assert ModelBank.stack([model]).log_likelihood(x)[0] == pytest.approx(expected, rel=1e-9)


@pytest.mark.usefixtures("forward_pass")
def test_bank_mixes_topologies_state_counts_and_missing_self_loops() -> None:
    """Models of different state counts in one flat run, ergodic bands and a state left at once (A[0, 0] = 0)."""
    rng = np.random.default_rng(7)
    models = [
        fit_hmm([gesture("hit_head", rng)], MemoryParams()),
        fit_hmm([gesture("strike_left", rng)], MemoryParams(topology="ergodic", n_states=4)),
        fit_hmm([gesture("cut_through", rng)[:5]], MemoryParams()),
        GaussianHmm(
            startprob=[1.0, 0.0, 0.0],
            transmat=[[0.0, 1.0, 0.0], [0.0, 0.6, 0.4], [0.0, 0.0, 1.0]],
            means=rng.normal(size=(3, 4)),
            covars=np.tile(0.5 * np.eye(4), (3, 1, 1)),
        ),
    ]
    x = gesture("strike_left", rng)
    expected = [_hmmlearn_score(m, x) for m in models]
    np.testing.assert_allclose(ModelBank.stack(models).log_likelihood(x), expected, rtol=1e-9, atol=1e-6)


@pytest.mark.usefixtures("forward_pass")
def test_many_sequences_in_one_pass_equal_one_pass_each(monkeypatch) -> None:
    """log_likelihoods: sequences of different lengths (one frame too), in chunks or not, exactly as alone."""
    rng = np.random.default_rng(8)
    models = [fit_hmm([gesture(a, rng)], MemoryParams()) for a in sorted(KEYFRAMES)[:4]]
    models.append(fit_hmm([gesture("hit_head", rng)], MemoryParams(topology="ergodic", n_states=4)))
    bank = ModelBank.stack(models)
    xs = [gesture(a, rng) for a in sorted(KEYFRAMES)] + [gesture("hit_head", rng)[:1], rng.normal(size=(7, 4))]
    alone = np.array([[_hmmlearn_score(m, x) for m in models] for x in xs])
    together = bank.log_likelihoods(xs)
    np.testing.assert_allclose(together, alone, rtol=1e-9, atol=1e-6)
    assert np.array_equal(together, np.array([bank.log_likelihood(x) for x in xs]))
    monkeypatch.setattr(forward, "EMISSION_BUDGET", 1)  # one sequence per chunk
    assert np.array_equal(bank.log_likelihoods(xs), together)
    assert bank.log_likelihoods([]).shape == (0, len(models))


def test_the_compiled_kernels_are_built() -> None:
    """CI and the benchmarks must measure the kernels, not the fallbacks."""
    for name, kernel in (("_forward_kernel", forward._kernel), ("_scaling_kernel", baum_welch._scaling_kernel)):
        assert kernel is not None, f"cil.agents.memory.{name} is missing: reinstall with a C compiler (pip install -e .)"


@pytest.mark.parametrize(
    "params",
    [MemoryParams(), MemoryParams(covariance_type="full"), MemoryParams(covariance_type="spherical"),
     MemoryParams(topology="ergodic", n_states=5)],
    ids=["left_to_right-diag", "left_to_right-full", "left_to_right-spherical", "ergodic-diag"],
)
def test_baum_welch_over_non_zero_transitions_fits_hmmlearns_models_bit_for_bit(params, monkeypatch) -> None:
    rng = np.random.default_rng(10)
    cases = [[gesture("hit_head", rng)], [gesture("strike_left", rng) for _ in range(4)],
             [gesture("cut_through", rng), gesture("cut_through", rng)[:40]], [gesture("hit_chest", rng)[:3]]]
    fitted = [fit_hmm(sequences, params) for sequences in cases]
    monkeypatch.setattr(baum_welch, "_scaling_kernel", None)  # hmmlearn fits alone
    for sequences, model in zip(cases, fitted):
        reference = fit_hmm(sequences, params)
        for field in ("startprob", "transmat", "means", "covars"):
            assert np.array_equal(getattr(model, field), getattr(reference, field)), field


@pytest.mark.parametrize("n_dims", [1, 4, 7, 8, 9, 130])
def test_compiled_diagonal_density_has_hmmlearns_bits(n_dims) -> None:
    """numpy sums 8 or more features pairwise, fewer in order: the kernel does both, and a zero
    variance is raised to the smallest normal double as hmmlearn does."""
    from hmmlearn.stats import log_multivariate_normal_density

    rng = np.random.default_rng(n_dims)
    means, covars = rng.normal(size=(6, n_dims)), rng.uniform(1e-6, 3.0, size=(6, n_dims))
    covars[0, 0] = 0.0
    x = 5 * rng.normal(size=(50, n_dims))
    expected = log_multivariate_normal_density(x, means, covars, "diag")
    assert np.array_equal(baum_welch.diag_log_density(x, means, covars), expected)


def test_scaled_forward_underflow_raises_as_hmmlearns() -> None:
    """fit_hmm catches this ValueError and fits again in log space."""
    from hmmlearn import _hmmc

    start, transmat = np.array([1.0, 0.0]), np.array([[0.9, 0.1], [0.0, 1.0]])
    frameprob = np.array([[1.0, 1.0], [0.0, 0.0]])
    with pytest.raises(ValueError, match="underflow"):
        _hmmc.forward_scaling(start, transmat, frameprob)
    with pytest.raises(ValueError, match="underflow"):
        baum_welch._scaling_kernel.forward_scaling(start, transmat, frameprob, np.empty((2, 2)), np.empty(2), 2, 2)


def test_scaled_backward_overflow_raises_instead_of_nan_posteriors() -> None:
    """A chain that must start in state 0, on frames only its last state explains: the forward
    scale per frame is tiny and hmmlearn's scaled backward pass overflows to inf (its posteriors
    would be NaN and so would the model). ``passes`` raises the ValueError that fit_hmm takes
    for underflow instead, and the log-space fit from the same start stays finite."""
    from hmmlearn import _hmmc

    from cil.agents.memory import _train

    n_states, n_frames = 20, 30
    transmat = np.diag(np.full(n_states, 0.5)) + np.diag(np.full(n_states - 1, 0.5), 1)
    transmat[-1, -1] = 1.0
    start, means, covars = np.eye(n_states)[0], np.arange(n_states, dtype=float)[:, None], np.ones((n_states, 1))
    x = np.full((n_frames, 1), n_states - 1.0)
    frameprob = np.exp(baum_welch.diag_log_density(x, means, covars))
    _, _, scaling = _hmmc.forward_scaling(start, transmat, frameprob)
    assert not np.isfinite(_hmmc.backward_scaling(start, transmat, frameprob, scaling)).all()
    with pytest.raises(ValueError, match="underflow"):
        baum_welch.passes(start, transmat, frameprob)
    fitted = _train._fit(x, [n_frames], (start, transmat, means, covars), np.ones(1), MemoryParams(), False, "log")
    assert all(np.isfinite(a).all() for a in fitted)


def test_kernels_refuse_buffers_they_would_misread() -> None:
    """A transposed array or another dtype is a TypeError: never read in the wrong order, and
    never the ValueError that fit_hmm takes for underflow (it would then refit in log space)."""
    transposed = np.ones((5, 3)).T
    with pytest.raises(TypeError, match="not C-contiguous"):
        baum_welch._scaling_kernel.xi_sum(np.ones((3, 5)), np.eye(5), np.ones((3, 5)), transposed, np.empty((5, 5)), 3, 5)
    with pytest.raises(TypeError, match="float64"):
        baum_welch._scaling_kernel.backward_scaling(np.eye(2, dtype=np.float32), np.ones((2, 2)), np.ones(2),
                                               np.empty((2, 2)), 2, 2)
    bank = ModelBank.stack([fit_hmm([gesture("hit_head", np.random.default_rng(11))], MemoryParams())])
    x = gesture("hit_head", np.random.default_rng(12))
    log_b = np.asfortranarray(bank.emission_log_prob(x))
    with pytest.raises(TypeError, match="not C-contiguous"):
        forward._kernel.forward(log_b, *bank._kernel_parts, bank.bounds, bank.ends, np.empty(1), len(x), log_b.shape[1],
                                len(bank.offsets), 1)
    log_b = np.ascontiguousarray(log_b)
    for ends in (np.array([-1]), np.array([log_b.shape[1]])):  # an end state outside the model's states
        with pytest.raises(ValueError, match="end state"):
            forward._kernel.forward(log_b, *bank._kernel_parts, bank.bounds, ends, np.empty(1), len(x), log_b.shape[1],
                                    len(bank.offsets), 1)


def test_compiled_and_numpy_passes_agree_to_rounding() -> None:
    rng = np.random.default_rng(9)
    actions = sorted(KEYFRAMES)
    models = [fit_hmm([gesture(actions[i % 9], rng)], MemoryParams()) for i in range(40)]
    models += [fit_hmm([gesture(a, rng)], MemoryParams(covariance_type="full")) for a in actions[:3]]
    models += [fit_hmm([gesture(a, rng)], MemoryParams(topology="ergodic", n_states=5)) for a in actions[:3]]
    xs = [gesture(a, rng) for a in actions] + [rng.normal(size=(30, 4)), np.concatenate([gesture(a, rng) for a in actions])]
    for bank, reachable in ((ModelBank.stack(models), 1.0), (ModelBank.stack(models, last_state_ends=True), 0.9)):
        compiled, numpy_pass = bank._compiled_likelihoods(xs), bank._numpy_likelihoods(xs)
        # a chain's last state may be out of a sequence's reach (-inf in both passes alike)
        assert np.isfinite(compiled).mean() >= reachable
        np.testing.assert_allclose(compiled, numpy_pass, rtol=1e-12, atol=0)


def test_log_densities_beyond_the_kernels_range_are_scored_by_numpy() -> None:
    """A frame billions of nats from every state (or NaN) is past the kernel's exponent range."""
    model = GaussianHmm(startprob=[1.0, 0.0], transmat=[[0.5, 0.5], [0.0, 1.0]], means=np.zeros((2, 2)),
                        covars=np.tile(1e-6 * np.eye(2), (2, 1, 1)))
    bank = ModelBank.stack([model])
    far = np.array([[0.0, 0.0], [1e5, 0.0], [0.0, 0.0]])  # log b ~ -5e15 at the middle frame
    assert bank.log_likelihood(far)[0] == bank._numpy_likelihoods([far])[0] < -1e15
    with np.errstate(invalid="ignore"):  # the numpy pass's NaN arithmetic
        assert np.isnan(bank.log_likelihood(np.array([[0.0, np.nan]]))[0])


@pytest.mark.parametrize(
    "sequences",
    [
        [np.array([[0.3, -0.2]])],  # T = 1
        [np.random.default_rng(3).normal(size=(3, 4))],  # T = 3 < 10 states
        [np.full((50, 4), 0.7)],  # constant signal: zero variance everywhere
        [np.full((50, 3), 0.7), np.full((2, 3), 0.1)],  # members of very different lengths
        [1e9 + np.random.default_rng(4).normal(size=(80, 2))],  # huge offset
    ],
    ids=["T=1", "T=3", "constant", "mixed-lengths", "huge-offset"],
)
@pytest.mark.parametrize("covariance_type", ["diag", "spherical", "full"])
def test_training_gives_a_valid_model_on_degenerate_input(sequences, covariance_type) -> None:
    params = MemoryParams(covariance_type=covariance_type)
    model = fit_hmm(sequences, params)
    assert model.n_states == state_count(sequences, params) <= min(len(s) for s in sequences)
    assert np.linalg.eigvalsh(model.covars).min() >= params.min_covar * (1 - 1e-9)
    if covariance_type == "spherical":  # one variance per state, on the diagonal
        variances = np.einsum("sdd->sd", model.covars)
        assert np.array_equal(model.covars, np.einsum("sd,de->sde", variances, np.eye(model.n_dims)))
        assert (variances == variances[:, :1]).all()
    scores = ModelBank.stack([model]).log_likelihood(sequences[0])
    assert np.isfinite(scores).all()


def test_sampling_follows_the_chain() -> None:
    rng = np.random.default_rng(5)
    model = fit_hmm([gesture("fist_up_down", rng)], MemoryParams())
    x = model.sample(150, np.random.default_rng(0))
    assert x.shape == (150, 4) and np.isfinite(x).all()
    np.testing.assert_array_equal(x, model.sample(150, np.random.default_rng(0)))


def test_pseudo_distance_eq8_and_symmetric_eq9() -> None:
    rng = np.random.default_rng(6)
    models = [fit_hmm([gesture(a, rng)], MemoryParams()) for a in ("strike_right", "strike_right", "hit_chest")]
    d = pseudo_distances(models, [150, 150, 150], n_samples=3, rng=np.random.default_rng(0))
    assert np.diag(d) == pytest.approx(0.0)  # D(l, l) = 0 exactly: the same model scores both terms
    assert not np.allclose(d, d.T)  # eq. 8 alone is asymmetric
    s = symmetric(d)
    np.testing.assert_array_equal(s, s.T)
    np.testing.assert_allclose(s, np.maximum((d + d.T) / 2, 0) - np.diag(np.diag(d)))
    assert 0 < s[0, 1] < s[0, 2] and s[0, 1] < s[1, 2]  # same action closer than another action


def test_cutoff_is_eq10() -> None:
    d = np.array([[0, 1, 4], [1, 0, 7], [4, 7, 0]], dtype=float)
    pairs = np.array([1.0, 4.0, 7.0])
    assert cutoff(d, 0.5) == pytest.approx(pairs.mean() - 0.5 * pairs.std())
    assert cutoff(d, 0.0) == pytest.approx(4.0)
    with pytest.raises(ValueError, match="at least two"):
        cutoff(np.zeros((1, 1)), 0.5)


def test_complete_link_needs_every_pair_within_the_cutoff() -> None:
    # 0-1 and 1-2 are close but 0-2 is not: single linkage would chain all three.
    d = np.array([[0, 1, 2.5, 9], [1, 0, 1, 9], [2.5, 1, 0, 9], [9, 9, 9, 0]], dtype=float)
    assert complete_link_clusters(d, 2.0) == [(0, 1), (2,), (3,)]
    assert complete_link_clusters(d, 3.0) == [(0, 1, 2), (3,)]
    assert complete_link_clusters(np.zeros((1, 1)), 0.0) == [(0,)]
    with pytest.raises(ValueError, match="finite"):
        complete_link_clusters(np.array([[0, np.nan], [np.nan, 0]]), 1.0)


def test_complete_link_clusters_are_scipys() -> None:
    """The numpy agglomeration cuts scipy's complete-link tree where it would (distances without ties)."""
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    rng = np.random.default_rng(13)
    for _ in range(300):
        points = rng.normal(size=(int(rng.integers(2, 30)), 3))
        d = np.linalg.norm(points[:, None] - points[None], axis=-1)
        threshold = float(np.quantile(d[np.triu_indices(len(d), k=1)], rng.uniform()))  # at a pair's distance too
        labels = fcluster(linkage(squareform(d, checks=False), method="complete"), t=threshold, criterion="distance")
        expected = sorted(tuple(int(i) for i in np.flatnonzero(labels == label)) for label in set(labels))
        assert complete_link_clusters(d, threshold) == expected


@pytest.mark.parametrize(
    ("prototypes", "exemplars", "expected"),
    [(1, 1, True), (2, 1, True), (0, 3, True), (0, 2, False), (1, 0, False), (2, 0, False), (0, 1, False)],
)
def test_minimum_elements_rule(prototypes: int, exemplars: int, expected: bool) -> None:
    assert qualifies(prototypes, exemplars, with_prototype=1, alone=3) is expected


def test_classical_mds_recovers_euclidean_configuration() -> None:
    points = np.random.default_rng(7).normal(size=(8, 3))
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    result = classical_mds(d, n_components=3)
    recovered = np.linalg.norm(result.coords[:, None] - result.coords[None], axis=-1)
    np.testing.assert_allclose(recovered, d, atol=1e-8)
    assert result.fit == pytest.approx(1.0)


def test_classical_mds_keeps_only_positive_eigenvalues() -> None:
    # Violates the triangle inequality: not embeddable, B has a negative eigenvalue.
    d = np.array([[0, 1, 5], [1, 0, 1], [5, 1, 0]], dtype=float)
    result = classical_mds(d, n_components=3)
    assert (result.eigenvalues < 0).any()
    assert result.coords.shape[1] == (result.eigenvalues > 0).sum()
    assert 0 < result.fit < 1



_TWO_LANES = """
import threading
import numpy  # loads BLAS, as every module of the memory that computes does
from threadpoolctl import ThreadpoolController
from cil.agents.memory._blas import single_blas_thread

def blas_threads():
    return {lib.num_threads for lib in ThreadpoolController().select(user_api="blas").lib_controllers}

first_inside, second_inside, first_left = threading.Event(), threading.Event(), threading.Event()
seen = {}

@single_blas_thread
def first():
    first_inside.set()
    assert second_inside.wait(10)

@single_blas_thread
def second():
    second_inside.set()
    assert first_left.wait(10)
    seen["inside, after the other left"] = blas_threads()

a = threading.Thread(target=lambda: (first(), first_left.set()))
a.start()
assert first_inside.wait(10)
b = threading.Thread(target=second)
b.start()
a.join(10)
b.join(10)
print(seen["inside, after the other left"], blas_threads())
"""


def test_blas_limit_holds_for_two_worker_threads_at_once() -> None:
    """The memory agent's two lanes compute at once: the first to leave must not lift the limit
    under the other (a fresh process, as an agent is: BLAS counts are process-wide)."""
    import subprocess
    import sys

    from tests.support.processes import REPO, child_env

    env = {**child_env(), "OPENBLAS_NUM_THREADS": "2"}
    out = subprocess.run([sys.executable, "-c", _TWO_LANES], cwd=REPO, env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["{1}", "{1}"]


_DIAGONAL_MEMORY = """
import sys
import numpy as np
from cil.agents.memory.memory import ConceptMemory
from cil.experiment.synthetic import gesture
memory, rng = ConceptMemory(), np.random.default_rng(0)
for n in range(12):
    memory.observe(gesture(("hit_head", "cut_through")[n % 2], rng), ("angry", "happy")[n % 2])
print(memory.ltm_size, memory.recognize(gesture("hit_head", rng)).effect,
      sorted(m for m in ("hmmlearn", "sklearn", "scipy") if m in sys.modules))
"""


def test_a_memory_of_diagonal_models_imports_no_hmmlearn_sklearn_or_scipy() -> None:
    """They are 2.4 s of every worker's and agent's start; the diagonal fit, forward pass and
    clustering are the memory's own (hmmlearn's bits), so learning, consolidating and recognising
    need none of them."""
    import subprocess
    import sys

    from tests.support.processes import REPO, child_env

    out = subprocess.run([sys.executable, "-c", _DIAGONAL_MEMORY], cwd=REPO, env=child_env(), capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    ltm_size, effect, imported = out.stdout.strip().split(maxsplit=2)
    assert int(ltm_size) >= 2 and effect == "angry" and imported == "[]"


def test_a_mistake_in_a_scaled_fit_is_raised_not_refitted_in_log_space(monkeypatch) -> None:
    """Only hmmlearn's underflow sends a fit to the log-space pass: any other ValueError would
    otherwise turn a bug into a slower fit with other last bits, silently."""
    def broken(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise ValueError("means has 8 bytes, expected 16 float64")

    monkeypatch.setattr(baum_welch, "fit_diagonal", broken)
    with pytest.raises(ValueError, match="expected 16 float64"):
        fit_hmm([gesture("hit_head", np.random.default_rng(14))], MemoryParams())
