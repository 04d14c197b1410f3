"""Lower confidence bounds: hand-computed values, coverage over seeded repetitions, scipy's BCa."""

from __future__ import annotations

import math
import re
import types

import numpy as np
import pytest
from scipy import stats

from scenarios.mdps.gridworld import GridWorld
from swarm.safety.bounds import (
    bca_lower_bound,
    bootstrap_means,
    chernoff_hoeffding_lower_bound,
    student_t_lower_bound,
    thomas_lower_bound,
    thomas_lower_bound_fixed_c,
)
from swarm.safety.ope import TabularMDP, pdis_samples, policy_value, sample_trajectories

DELTA = 0.05
REPS = 300
# failures allowed over REPS repetitions: delta * REPS plus 3 binomial standard deviations
MAX_FAILURES = DELTA * REPS + 3 * math.sqrt(DELTA * (1 - DELTA) * REPS)


# ---------------------------------------------------------------- hand-computed values


def test_chernoff_hoeffding_by_hand():
    x = np.array([0.2, 0.4, 0.6, 0.8])
    # 0.5 - 1 * sqrt(ln(10) / 8) = 0.5 - sqrt(0.287823) = 0.5 - 0.536492
    assert chernoff_hoeffding_lower_bound(x, 0.1, 0.0, 1.0) == pytest.approx(
        -0.0364915066, abs=1e-9
    )
    # range [-1, 1]: twice the width
    assert chernoff_hoeffding_lower_bound(x, 0.1, -1.0, 1.0) == pytest.approx(
        -0.5729830132, abs=1e-9
    )


def test_thomas_fixed_c_by_hand_and_against_theorem_1():
    x = np.array([0.0, 1.0, 2.0, 5.0])
    # c = 3: Y = (0, 1, 2, 3), mean 1.5; ln(2 / 0.5) = ln 4 = 1.386294
    # 7 c ln4 / (3 (n - 1)) = 7 ln4 / 3 = 3.234687
    # (1/n) sqrt(ln4 / (n - 1) * sum_{i,j} (Y_i - Y_j)^2) = 0.25 sqrt(ln4 / 3 * 40) = 1.074823
    assert thomas_lower_bound_fixed_c(x, 0.5, 3.0) == pytest.approx(-2.8095102239, abs=1e-9)
    # Theorem 1 as printed (c_i = c for all i), with its double sum, on random data
    rng = np.random.default_rng(0)
    x = rng.exponential(2.0, size=30)
    c, delta = 4.0, 0.1
    y = np.minimum(x, c)
    n = x.size
    inv = 1.0 / (n / c)  # (sum_i 1 / c_i)^-1
    log_term = math.log(2 / delta)
    pair_sum = np.sum((y[:, None] / c - y[None, :] / c) ** 2)
    theorem = (
        inv * np.sum(y / c)
        - inv * 7 * n * log_term / (3 * (n - 1))
        - inv * math.sqrt(log_term / (n - 1) * pair_sum)
    )
    assert thomas_lower_bound_fixed_c(x, delta, c) == pytest.approx(theorem, rel=1e-12)


def test_thomas_lower_shift_is_equivariant():
    x = np.random.default_rng(1).exponential(1.0, size=200)
    assert thomas_lower_bound(x + 5.0, 0.05, lower=5.0) == pytest.approx(
        thomas_lower_bound(x, 0.05) + 5.0, rel=1e-12
    )
    # the threshold is chosen on the first 1/20 only: changing the others' order changes nothing
    # about c, and the bound on D_post depends on D_post as a set
    head, tail = x[:10], x[10:]
    assert thomas_lower_bound(np.concatenate([head, tail[::-1]]), 0.05) == pytest.approx(
        thomas_lower_bound(x, 0.05), rel=1e-12
    )


def test_thomas_chooses_c_on_d_pre_and_bounds_d_post_only():
    # reference by brute force: the c maximizing the formula on D_pre (predicted for |D_post|) over
    # a dense grid, then the fixed-c bound on D_post alone. The paper's split is what makes the
    # bound valid: c chosen on the samples it bounds would be optimistic.
    x = np.random.default_rng(7).exponential(1.0, size=400)
    n_pre = 20  # floor(0.05 * 400)
    pre, post = x[:n_pre], x[n_pre:]
    log_term = math.log(2.0 / 0.05)

    def predicted(c):
        y = np.minimum(pre, c)
        return (
            y.mean()
            - 7.0 * c * log_term / (3.0 * (post.size - 1))
            - math.sqrt(2.0 * log_term * y.var(ddof=1) / post.size)
        )

    grid = np.concatenate([pre, np.geomspace(pre.max() * 1e-3, pre.max(), 20_000)])
    c_ref = grid[int(np.argmax([predicted(c) for c in grid]))]
    got = thomas_lower_bound(x, 0.05)
    assert got == pytest.approx(thomas_lower_bound_fixed_c(post, 0.05, c_ref), abs=2e-4)
    # D_post's values enter only through the fixed-c bound: replacing them changes the result
    # exactly as the fixed-c bound with the same c changes
    other = np.random.default_rng(8).exponential(1.0, size=post.size)
    assert thomas_lower_bound(np.concatenate([pre, other]), 0.05) == pytest.approx(
        got
        - thomas_lower_bound_fixed_c(post, 0.05, c_ref)
        + thomas_lower_bound_fixed_c(other, 0.05, c_ref),
        abs=4e-4,
    )
    # and the bound is not the one with c chosen on all the samples (the optimistic variant)
    y_all = [np.minimum(x, c) for c in grid]
    c_all = grid[
        int(
            np.argmax(
                [
                    y.mean()
                    - 7.0 * c * log_term / (3.0 * (x.size - 1))
                    - math.sqrt(2.0 * log_term * y.var(ddof=1) / x.size)
                    for y, c in zip(y_all, grid, strict=True)
                ]
            )
        )
    ]
    assert abs(got - thomas_lower_bound_fixed_c(x, 0.05, c_all)) > 1e-3


def test_student_t_by_hand():
    # mean 2.5, s = sqrt(5 / 3) = 1.290994, t_{0.95, 3} = 2.353363
    assert student_t_lower_bound(np.array([1.0, 2.0, 3.0, 4.0]), 0.05) == pytest.approx(
        2.5 - 2.3533634348 * 1.2909944487 / 2.0, abs=1e-8
    )


# ---------------------------------------------------------------- BCa against scipy


def test_bca_equals_scipy_on_the_same_bootstrap_distribution():
    x = np.random.default_rng(2).lognormal(0.0, 1.0, size=40)
    means = bootstrap_means(x, np.random.default_rng(3), 4000)
    mine = bca_lower_bound(x, DELTA, means=means)
    ref = stats.bootstrap(
        (x,),
        np.mean,
        confidence_level=1 - DELTA,
        alternative="greater",
        method="BCa",
        n_resamples=0,
        bootstrap_result=types.SimpleNamespace(bootstrap_distribution=means),
    )
    assert mine == pytest.approx(ref.confidence_interval.low, rel=1e-12)


def test_bca_close_to_scipy_with_independent_resamples():
    x = np.random.default_rng(4).lognormal(0.0, 1.0, size=60)
    mine = bca_lower_bound(x, DELTA, np.random.default_rng(5), n_resamples=20000)
    ref = stats.bootstrap(
        (x,),
        np.mean,
        confidence_level=1 - DELTA,
        alternative="greater",
        method="BCa",
        n_resamples=20000,
        rng=np.random.default_rng(6),
    )
    # two Monte Carlo estimates of the same quantile: within a tenth of the bootstrap SE
    assert abs(mine - ref.confidence_interval.low) < 0.1 * ref.standard_error
    # BCa differs from the plain percentile bound on this skewed sample (z0 and a matter)
    percentile = np.quantile(bootstrap_means(x, np.random.default_rng(5), 20000), DELTA)
    assert abs(mine - percentile) > 0.1 * ref.standard_error


def test_bca_degenerate_sample_is_its_value():
    assert bca_lower_bound(np.full(5, 2.5), DELTA, np.random.default_rng(0)) == 2.5


# ---------------------------------------------------------------- coverage


@pytest.fixture(scope="module")
def pdis_reps() -> tuple[np.ndarray, float, float]:
    """REPS datasets of 100 PDIS samples on the grid world (horizon 10), with the exact value."""
    world = GridWorld()
    mdp = TabularMDP.from_gridworld(world)
    _, _, greedy = world.value_iteration()
    optimal = np.eye(world.n_actions)[greedy]
    behavior = 0.5 * optimal + 0.5 * world.uniform_policy()
    target = 0.8 * optimal + 0.2 * world.uniform_policy()
    data = sample_trajectories(mdp, behavior, REPS * 100, 10, np.random.default_rng(11))
    x = pdis_samples(data, target).reshape(REPS, 100)
    rho_max = 0.84 / 0.6  # largest pi_e / pi_b; rewards are in [0, 1]
    upper = float(np.sum(0.95 ** np.arange(10) * rho_max ** np.arange(1, 11)))
    return x, policy_value(mdp, target, 10), upper


def test_exact_bounds_cover_importance_sampled_returns(pdis_reps):
    x, true_mean, upper = pdis_reps
    ch = np.array([chernoff_hoeffding_lower_bound(r, DELTA, 0.0, upper) for r in x])
    th = np.array([thomas_lower_bound(r, DELTA) for r in x])
    assert np.sum(ch > true_mean) <= MAX_FAILURES
    assert np.sum(th > true_mean) <= MAX_FAILURES
    # not vacuous: Thomas's bound is far tighter than Chernoff-Hoeffding's on heavy-tailed samples
    assert np.mean(th) > np.mean(ch) + 1.0
    assert np.mean(th) > 0.0


def test_exact_bounds_cover_bernoulli_means():
    rng = np.random.default_rng(12)
    p = 0.3
    x = (rng.random((REPS, 50)) < p).astype(float)
    ch = np.array([chernoff_hoeffding_lower_bound(r, DELTA, 0.0, 1.0) for r in x])
    th = np.array([thomas_lower_bound(r, DELTA) for r in x])
    assert np.sum(ch > p) <= MAX_FAILURES
    assert np.sum(th > p) <= MAX_FAILURES
    assert np.mean(ch) > p - 0.2  # width sqrt(ln 20 / 100) = 0.173


def test_approximate_bounds_cover_normal_samples_near_nominal():
    rng = np.random.default_rng(13)
    x = rng.normal(1.0, 2.0, size=(REPS, 30))
    t_fail = sum(student_t_lower_bound(r, DELTA) > 1.0 for r in x)
    b_fail = sum(
        bca_lower_bound(r, DELTA, np.random.default_rng(100 + i), n_resamples=1000) > 1.0
        for i, r in enumerate(x)
    )
    low = DELTA * REPS - 3 * math.sqrt(DELTA * (1 - DELTA) * REPS)
    assert (
        low <= t_fail <= MAX_FAILURES
    )  # exact for normal samples: failures near delta * REPS (measured 8)
    assert b_fail <= MAX_FAILURES + 5  # BCa is ~(1 - delta) here (measured 12 of 300)


# ---------------------------------------------------------------- validation


def test_bound_validation_messages():
    x = np.array([0.2, 0.4, 0.6, 0.8])
    with pytest.raises(ValueError, match=re.escape("delta must be in (0, 1), got 1.0")):
        student_t_lower_bound(x, 1.0)
    for bad in ("0.1", True, None):  # a string was parsed by float(), True taken as 1
        with pytest.raises(
            ValueError, match=re.escape(f"delta must be a number in (0, 1), got {bad!r}")
        ):
            chernoff_hoeffding_lower_bound(x, bad, 0.0, 1.0)
    assert chernoff_hoeffding_lower_bound(x, np.float32(0.25), 0.0, 1.0) == pytest.approx(
        chernoff_hoeffding_lower_bound(x, 0.25, 0.0, 1.0)
    )
    with pytest.raises(
        ValueError, match=re.escape("samples must lie in [a, b] = [0.0, 0.5], got [0.2, 0.8]")
    ):
        chernoff_hoeffding_lower_bound(x, 0.1, 0.0, 0.5)
    with pytest.raises(
        ValueError, match=re.escape("the range must be finite with b > a, got a=1.0, b=0.0")
    ):
        chernoff_hoeffding_lower_bound(x, 0.1, 1.0, 0.0)
    with pytest.raises(
        ValueError, match=re.escape("samples must be a 1-d array, got shape (2, 2)")
    ):
        thomas_lower_bound(x.reshape(2, 2), 0.1)
    with pytest.raises(ValueError, match=re.escape("samples must be >= lower = 0.3, got min 0.2")):
        thomas_lower_bound(x, 0.1, lower=0.3)
    with pytest.raises(ValueError, match=re.escape("need at least 4 samples, got 3")):
        thomas_lower_bound(x[:3], 0.1)
    with pytest.raises(ValueError, match=re.escape("c must be finite and > 0, got 0.0")):
        thomas_lower_bound_fixed_c(x, 0.1, 0.0)
    with pytest.raises(
        ValueError, match=re.escape("bca_lower_bound needs rng (or precomputed means), got neither")
    ):
        bca_lower_bound(x, 0.1)
    with pytest.raises(ValueError, match=re.escape("samples must be finite")):
        student_t_lower_bound(np.array([1.0, np.nan]), 0.1)


def test_lower_must_be_finite_and_numpy_integers_are_integers():
    x = np.random.default_rng(0).exponential(1.0, size=40)
    for fn in (
        lambda: thomas_lower_bound(x, 0.05, lower=math.nan),
        lambda: thomas_lower_bound_fixed_c(x, 0.05, 1.0, lower=-math.inf),
    ):
        with pytest.raises(ValueError, match="lower must be finite, got"):
            fn()
    a = bootstrap_means(x, np.random.default_rng(1), np.int64(50))
    b = bootstrap_means(x, np.random.default_rng(1), 50)
    np.testing.assert_array_equal(a, b)


def test_bootstrap_refuses_a_seed_in_place_of_a_generator():
    # an int seed used to fail deep inside with AttributeError: 'int' has no attribute 'integers'
    x = np.array([0.0, 1.0, 3.0])
    message = "rng must be a numpy.random.Generator (e.g. np.random.default_rng(0)), got int"
    with pytest.raises(ValueError, match=re.escape(message)):
        bca_lower_bound(x, 0.05, 3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=re.escape(message)):
        bootstrap_means(x, 3, 10)  # type: ignore[arg-type]
    assert bootstrap_means(x, np.random.default_rng(0), 10).shape == (10,)
