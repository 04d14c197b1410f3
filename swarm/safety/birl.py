"""Bayesian IRL by MCMC and high-confidence bounds on a policy's loss without the true reward.

Seed 2 (Niekum), "Safe imitation learning": bound the *expected value difference* of an evaluation
policy, ``EVD(pi_eval, R) = V*_R - V^{pi_eval}_R`` (both from the start distribution), when the
reward ``R(s) = w . phi(s)`` is unknown and only demonstrations ``D`` of ``(s, a)`` pairs are seen.

Bayesian IRL (Ramachandran & Amir 2007). The demonstrator is softmax-optimal with temperature
(confidence) ``c``:

    P(D | R) = prod_{(s, a) in D} exp(c Q*(s, a; R)) / sum_{b in A} exp(c Q*(s, b; R))

(:func:`demo_log_likelihood`), and ``P(R | D) ∝ P(D | R) P(R)``. As in Brown & Niekum's code,
``w`` lives on the L1 unit sphere ``{|w|_1 = 1}`` with a uniform prior (with one-hot features,
``R(s) in [-1, 1]``). :class:`PolicyWalkBIRL` samples the posterior by Metropolis-Hastings: the
chain moves ``v in R^k`` with a symmetric Gaussian step, under the target
``exp(-|v|_1) P(D | w = v / |v|_1)``. Because ``|v_i| ~ Exp(1)`` with random signs makes
``v / |v|_1`` uniform on the L1 sphere, the ``w``-marginal of that target is exactly the posterior
under the uniform prior, and the symmetric proposal makes the acceptance ratio just the ratio of
targets. Each proposal is solved by policy iteration warm-started from the current sample's
optimal policy (PolicyWalk's trick, Ramachandran & Amir 2007), which gives exact ``Q*``.

alpha-Value-at-Risk bound (Brown & Niekum, "Efficient probabilistic performance bounds for inverse
reinforcement learning", AAAI 2018). With posterior samples ``w_1 .. w_N``,
``Z_i = EVD(pi_eval, w_i)``; the seed's ``nu_alpha(Z) = F_Z^-1(alpha) = inf{z : F_Z(z) >= alpha}``
is the alpha-quantile of the EVD under the posterior, and the bound is a single-sided
``(1 - delta)`` upper confidence bound on it from the finite sample: the order statistic
``Z_(k)`` (sorted ascending, 1-based) with

- ``method="binomial"`` (default, exact for i.i.d. samples): the smallest ``k`` with
  ``P(Binomial(N, alpha) <= k - 1) >= 1 - delta``; then ``P(Z_(k) >= nu_alpha) >= 1 - delta``
  because fewer than ``k`` of the ``N`` samples fall below ``nu_alpha``;
- ``method="normal"``: the normal approximation the paper's code uses
  (``percentile_confidence_upper_bnd`` in ``dsbrown1331/aaai-2018-code``,
  ``scripts/AAAI/bound_methods.py``): ``k = ceil(N alpha + z_{1-delta} sqrt(N alpha (1 - alpha))
  - 0.5)``.

The paper's Table 1 thins a 10,000-step chain (burn 100, keep every 20th) before taking the order
statistic; MCMC samples are correlated, so the ``(1 - delta)`` statement is only approximate for
them (thinning is what ``thin`` is for).

Hoeffding-style comparison (Syed & Schapire 2008, the seed's Corollary 2, eq. 28): with ``m``
demonstrations, ``k`` features and discount ``gamma``, with probability ``1 - delta``
``|V^{pi*}(R*) - V^{pi_hat}(R*)| <= eps = 3 / (1 - gamma) sqrt(2 / m ln(2k / delta))``
(:func:`syed_schapire_bound`), and eq. 27 ``m >= 2 / ((eps / 3)(1 - gamma))^2 ln(2k / delta)``
demonstrations suffice for a given ``eps`` (:func:`syed_schapire_demos_needed`). It is a
worst case over all ``|w|_1 <= 1``, whatever their likelihood given the demonstrations.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp, ndtri
from scipy.stats import binom

from scenarios.mdps.feature_grid import FeatureGrid
from swarm.checks import check_number
from swarm.safety._checks import check_int, check_rng

__all__ = [
    "Chain",
    "PolicyWalkBIRL",
    "demo_log_likelihood",
    "demo_pairs",
    "expected_value_difference",
    "policy_walk",
    "syed_schapire_bound",
    "syed_schapire_demos_needed",
    "value_at_risk",
    "var_order_index",
    "var_upper_bound",
]

_VAR_METHODS = ("binomial", "normal")


def _check_prob(name: str, value: object) -> float:
    v = float(value)  # type: ignore[arg-type]
    if not (0.0 < v < 1.0):
        raise ValueError(f"{name} must be in (0, 1), got {value!r}")
    return v


def _check_demos(demos: np.ndarray, n_states: int, n_actions: int) -> np.ndarray:
    d = np.asarray(demos)
    if d.ndim != 2 or d.shape[1] != 2:
        raise ValueError(f"demos must have shape (n, 2) of (state, action) ints, got {d.shape}")
    if d.size and not np.issubdtype(d.dtype, np.integer):
        raise ValueError(f"demos must be ints, got dtype {d.dtype}")
    d = d.astype(np.int64)
    if d.size:
        if d[:, 0].min() < 0 or d[:, 0].max() >= n_states:
            raise ValueError(
                f"demo states must be in [0, {n_states}), got [{d[:, 0].min()}, {d[:, 0].max()}]"
            )
        if d[:, 1].min() < 0 or d[:, 1].max() >= n_actions:
            raise ValueError(
                f"demo actions must be in [0, {n_actions}), got [{d[:, 1].min()}, {d[:, 1].max()}]"
            )
    return d


def demo_pairs(
    states: np.ndarray, actions: np.ndarray, remove_duplicates: bool = True
) -> np.ndarray:
    """The ``(s, a)`` pairs of trajectories, as BIRL consumes them.

    Args:
        states: ``(H,)`` or ``(m, H)`` ints.
        actions: same shape.
        remove_duplicates: keep each distinct pair once, in order of first appearance (the
            paper's experiments do: a deterministic demonstrator that loops would otherwise
            repeat the same pair up to the horizon).

    Returns:
        ``(n, 2)`` int64 ``(state, action)`` rows.
    """
    st, ac = np.asarray(states), np.asarray(actions)
    if st.shape != ac.shape or st.ndim not in (1, 2):
        raise ValueError(
            f"states and actions must have the same shape (H,) or (m, H), got {st.shape} and "
            f"{ac.shape}"
        )
    pairs = np.stack([st.reshape(-1), ac.reshape(-1)], axis=1).astype(np.int64)
    if not remove_duplicates:
        return pairs
    _, first = np.unique(pairs, axis=0, return_index=True)
    return pairs[np.sort(first)]


def demo_log_likelihood(q_values: np.ndarray, demos: np.ndarray, c: float) -> float:
    """``log P(D | R) = sum_{(s, a) in D} (c Q(s, a) - log sum_b exp(c Q(s, b)))``.

    Args:
        q_values: ``(S, A)`` ``Q*(., .; R)``.
        demos: ``(n, 2)`` int ``(state, action)`` pairs (``n = 0``: log-likelihood 0).
        c: the demonstrator's confidence (inverse temperature), > 0.
    """
    q = np.asarray(q_values, dtype=np.float64)
    if q.ndim != 2:
        raise ValueError(f"q_values must have shape (S, A), got {q.shape}")
    c = check_number("c", c)
    d = _check_demos(demos, q.shape[0], q.shape[1])
    if d.shape[0] == 0:
        return 0.0
    cq = c * q[d[:, 0]]
    return float(np.sum(cq[np.arange(d.shape[0]), d[:, 1]] - logsumexp(cq, axis=1)))


def expected_value_difference(
    grid: FeatureGrid, policy: np.ndarray, weights: np.ndarray | None = None
) -> float:
    """``EVD(pi, w) = V*(w) - V^pi(w)``, exact, from the start distribution (>= 0).

    Args:
        grid: the world.
        policy: ``(S,)`` int or ``(S, A)``.
        weights: ``(k,)``; None means the true weights ``grid.weights``.
    """
    w = grid.weights if weights is None else np.asarray(weights, dtype=np.float64)
    v_star, _, _ = grid.policy_iteration(w)
    best = float(grid.start @ v_star)
    d = best - grid.expected_value(policy, w)
    # an optimal policy's value can exceed V* by round-off (about 1e-16): that is 0, not a gain
    return 0.0 if -1e-9 * max(1.0, abs(best)) < d < 0.0 else d


@dataclass(frozen=True)
class Chain:
    """The kept states of a :func:`policy_walk` chain.

    Attributes:
        samples: ``(N, k)`` weights on the L1 sphere.
        log_likelihoods: ``(N,)`` the log-likelihood of each.
        optimal_values: ``(N,)`` ``E_{s_0}[V*(s_0; w_i)]``.
        policies: ``(N, S)`` an optimal policy of each.
        q_values: ``(N, S, A)`` ``Q*(., .; w_i)`` (only with ``keep_q``, else None).
        acceptance_rate: share of accepted proposals over the whole chain.
        map_weights: ``(k,)`` the visited weights with the highest likelihood.
    """

    samples: np.ndarray
    log_likelihoods: np.ndarray
    optimal_values: np.ndarray
    policies: np.ndarray
    q_values: np.ndarray | None
    acceptance_rate: float
    map_weights: np.ndarray


def policy_walk(
    grid: FeatureGrid,
    log_likelihood: Callable[[np.ndarray, np.ndarray, np.ndarray], float],
    rng: np.random.Generator,
    n_samples: int,
    step: float,
    burn: int,
    thin: int,
    keep_q: bool = False,
) -> Chain:
    """PolicyWalk's Metropolis-Hastings chain on the L1 sphere for any likelihood of ``w``.

    The chain moves ``v in R^k`` by a symmetric Gaussian step of standard deviation ``step``
    under the target ``exp(-|v|_1) L(w)``, ``w = v / |v|_1`` (so the ``w``-marginal is the
    posterior under the uniform prior on the sphere, module docstring); each proposal is solved
    by policy iteration warm-started from the current policy. It burns ``burn`` steps, then
    keeps every ``thin``-th until ``n_samples`` are kept. The random numbers are drawn in a
    fixed order (start, then per step: proposal, acceptance), so two likelihoods that agree give
    the same chain.

    Args:
        grid: the world (dynamics, features, start distribution; its weights are not used).
        log_likelihood: ``(w (k,), Q* (S, A), optimal policy (S,)) -> log L(w)``.
        rng: the chain's only source of randomness.
        n_samples, step, burn, thin: checked by the caller.
        keep_q: also keep each kept sample's ``Q*``.
    """
    k = grid.n_features
    v = rng.exponential(1.0, k) * rng.choice(np.array([-1.0, 1.0]), k)
    w = v / np.abs(v).sum()
    val, q, pi = grid.policy_iteration(w)
    ll = float(log_likelihood(w, q, pi))
    log_target = ll - np.abs(v).sum()
    samples = np.empty((n_samples, k))
    lls = np.empty(n_samples)
    opt = np.empty(n_samples)
    pols = np.empty((n_samples, grid.n_states), dtype=np.int64)
    qs = np.empty((n_samples, grid.n_states, grid.n_actions)) if keep_q else None
    best_ll, best_w = -np.inf, w
    accepted, total = 0, burn + n_samples * thin
    kept = 0
    for it in range(total):
        v_new = v + step * rng.standard_normal(k)
        norm = np.abs(v_new).sum()
        if norm > 0.0:
            w_new = v_new / norm
            val_new, q_new, pi_new = grid.policy_iteration(w_new, init_policy=pi)
            ll_new = float(log_likelihood(w_new, q_new, pi_new))
            lt_new = ll_new - norm
            if math.log(rng.random()) < lt_new - log_target:
                v, w, val, q, pi, ll, log_target = (
                    v_new,
                    w_new,
                    val_new,
                    q_new,
                    pi_new,
                    ll_new,
                    lt_new,
                )
                accepted += 1
        if ll > best_ll:
            best_ll, best_w = ll, w
        if it >= burn and (it - burn) % thin == thin - 1:
            samples[kept], lls[kept] = w, ll
            opt[kept], pols[kept] = grid.start @ val, pi
            if qs is not None:
                qs[kept] = q
            kept += 1
    return Chain(samples, lls, opt, pols, qs, accepted / total, best_w)


class PolicyWalkBIRL:
    """Bayesian IRL posterior samples by Metropolis-Hastings on the L1 sphere (module docstring).

    Hyperparameters:
        c: demonstrator confidence in the softmax likelihood, > 0.
        n_samples: posterior samples kept, >= 1.
        step: standard deviation of the Gaussian proposal step in the lifted space ``v``
            (``E|v|_1 = k`` under the prior), > 0.
        burn: chain steps discarded first, >= 0.
        thin: keep every ``thin``-th step after the burn-in, >= 1.

    Attributes (after :meth:`fit`):
        samples_: ``(n_samples, k)`` posterior weights, each with ``|w|_1 = 1``.
        log_likelihoods_: ``(n_samples,)`` ``log P(D | w_i)``.
        optimal_values_: ``(n_samples,)`` ``E_{s_0}[V*(s_0; w_i)]``.
        policies_: ``(n_samples, S)`` an optimal policy of each sample.
        acceptance_rate_: share of accepted proposals over the whole chain.
        map_weights_: ``(k,)`` the visited weights with the highest posterior density.
        grid_: the world it was fitted on (``evd_samples`` refuses another).
    """

    def __init__(
        self,
        c: float = 50.0,
        n_samples: int = 500,
        step: float = 0.3,
        burn: int = 200,
        thin: int = 4,
    ) -> None:
        self.c = c
        self.n_samples = n_samples
        self.step = step
        self.burn = burn
        self.thin = thin

    def fit(self, grid: FeatureGrid, demos: np.ndarray, rng: np.random.Generator) -> PolicyWalkBIRL:
        """Run the chain on ``demos (n, 2)`` ``(state, action)`` pairs of ``grid``.

        Only ``grid``'s dynamics, features and start distribution are used, never its weights.

        Args:
            grid: the world (dynamics, features ``phi``, start distribution).
            demos: ``(n, 2)`` int ``(state, action)`` pairs, ``n >= 1``.
            rng: the chain's only source of randomness.

        Returns:
            ``self``, with ``samples_ (n_samples, k)`` on the L1 sphere, ``acceptance_rate_`` and
            the samples' optimal policies cached for :meth:`evd_samples`.

        Raises:
            ValueError: a bad hyperparameter, demonstrations of the wrong shape, dtype or range,
                or ``rng`` not a ``numpy.random.Generator``.
        """
        check_rng(rng)
        c = check_number("c", self.c)
        n_samples, step, burn, thin = self._chain_params()
        d = _check_demos(demos, grid.n_states, grid.n_actions)
        chain = policy_walk(
            grid, lambda w, q, pi: demo_log_likelihood(q, d, c), rng, n_samples, step, burn, thin
        )
        self._store(grid, chain)
        return self

    def _chain_params(self) -> tuple[int, float, int, int]:
        """``(n_samples, step, burn, thin)``, checked (for :func:`policy_walk`)."""
        return (
            check_int("n_samples", self.n_samples, 1),
            check_number("step", self.step),
            check_int("burn", self.burn, 0),
            check_int("thin", self.thin, 1),
        )

    def _store(self, grid: FeatureGrid, chain: Chain) -> None:
        """Keep a chain's output as the fitted attributes."""
        self.grid_ = grid
        self.samples_ = chain.samples
        self.log_likelihoods_ = chain.log_likelihoods
        self.optimal_values_ = chain.optimal_values
        self.policies_ = chain.policies
        self.acceptance_rate_ = chain.acceptance_rate
        # the uniform prior on the sphere: the posterior mode is the likelihood's maximum
        self.map_weights_ = chain.map_weights

    def evd_samples(self, grid: FeatureGrid, eval_policy: np.ndarray) -> np.ndarray:
        """``(n_samples,)`` ``Z_i = EVD(pi_eval, w_i) = V*(w_i) - w_i . mu(pi_eval)``.

        Args:
            grid: the world the chain was fitted on (another one is refused: the cached optimal
                values belong to it).
            eval_policy: ``(S,)`` int deterministic or ``(S, A)`` stochastic policy to evaluate.

        Raises:
            ValueError: not fitted, another world, or a policy of the wrong shape.
        """
        if not hasattr(self, "samples_"):
            raise ValueError("PolicyWalkBIRL is not fitted: call fit(grid, demos, rng) first")
        if self.samples_.shape[1] != grid.n_features:
            raise ValueError(
                f"grid has {grid.n_features} features, the samples have {self.samples_.shape[1]}"
            )
        if not _same_world(grid, self.grid_):
            raise ValueError(
                "evd_samples needs the world the posterior was fitted on (the optimal values are "
                "cached per sample), got a FeatureGrid with other features, dynamics, start "
                "states or discount"
            )
        mu = grid.feature_expectations(eval_policy)
        return self.optimal_values_ - self.samples_ @ mu


def _same_world(a: FeatureGrid, b: FeatureGrid) -> bool:
    """Same features, dynamics, start distribution and discount (weights may differ)."""
    return a is b or (
        a.gamma == b.gamma
        and a.features.shape == b.features.shape
        and np.array_equal(a.features, b.features)
        and np.array_equal(a.transitions, b.transitions)
        and np.array_equal(a.start, b.start)
    )


def _check_samples(z: np.ndarray) -> np.ndarray:
    arr = np.asarray(z, dtype=np.float64)
    if arr.ndim != 1 or arr.size < 1:
        raise ValueError(f"samples must be a non-empty 1-d array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("samples must be finite")
    return arr


def value_at_risk(z: np.ndarray, alpha: float) -> float:
    """Empirical ``nu_alpha = inf{z : F_N(z) >= alpha}``: ``Z_(ceil(alpha N))``, sorted ascending."""
    arr = np.sort(_check_samples(z))
    a = _check_prob("alpha", alpha)
    return float(arr[max(math.ceil(a * arr.size - 1e-12), 1) - 1])


def var_order_index(n: int, alpha: float, delta: float, method: str = "binomial") -> int:
    """The 1-based order statistic ``k`` whose value upper-bounds ``nu_alpha`` w.p. ``1 - delta``.

    Raises:
        ValueError: on an unknown ``method``, or when no order statistic of ``n`` samples is
            such a bound (``binomial`` needs ``1 - alpha^n >= 1 - delta``).
    """
    n = check_int("n", n, 1)
    a = _check_prob("alpha", alpha)
    dl = _check_prob("delta", delta)
    if method not in _VAR_METHODS:
        raise ValueError(f"method must be one of {_VAR_METHODS}, got {method!r}")
    if method == "normal":
        k = math.ceil(n * a + ndtri(1.0 - dl) * math.sqrt(n * a * (1.0 - a)) - 0.5)
        k = max(k, 1)
    else:
        j = int(binom.ppf(1.0 - dl, n, a))  # smallest j with P(Bin <= j) >= 1 - delta
        while j > 0 and binom.cdf(j - 1, n, a) >= 1.0 - dl:
            j -= 1
        while binom.cdf(j, n, a) < 1.0 - dl:
            j += 1
        k = j + 1
    if k > n:
        need = math.ceil(math.log(dl) / math.log(a))
        raise ValueError(
            f"{n} samples are too few for a (1 - {dl}) upper bound on the {a}-quantile "
            f"({method}: order statistic {k} > {n}); binomial needs at least {need}"
        )
    return k


def var_upper_bound(
    z: np.ndarray, alpha: float = 0.95, delta: float = 0.05, method: str = "binomial"
) -> float:
    """``(1 - delta)`` upper confidence bound on the alpha-VaR of the distribution of ``z``.

    Args:
        z: ``(N,)`` samples (e.g. :meth:`PolicyWalkBIRL.evd_samples`).
        alpha: the quantile, in (0, 1).
        delta: ``1 -`` the confidence, in (0, 1).
        method: ``"binomial"`` (exact for i.i.d. samples) or ``"normal"`` (the paper's code).

    Returns:
        ``Z_(k)`` with ``k`` from :func:`var_order_index`.
    """
    arr = np.sort(_check_samples(z))
    return float(arr[var_order_index(arr.size, alpha, delta, method) - 1])


def syed_schapire_bound(m: int, gamma: float, k: int, delta: float) -> float:
    """The seed's eq. 28: ``eps = 3 / (1 - gamma) sqrt(2 / m ln(2k / delta))``."""
    m = check_int("m", m, 1)
    k = check_int("k", k, 1)
    g = float(gamma)
    if not (0.0 <= g < 1.0):
        raise ValueError(f"gamma must be in [0, 1), got {gamma!r}")
    dl = _check_prob("delta", delta)
    return 3.0 / (1.0 - g) * math.sqrt(2.0 / m * math.log(2.0 * k / dl))


def syed_schapire_demos_needed(eps: float, gamma: float, k: int, delta: float) -> int:
    """The seed's eq. 27: the smallest integer ``m >= 2 / ((eps / 3)(1 - gamma))^2 ln(2k / delta)``."""
    e = check_number("eps", eps)
    k = check_int("k", k, 1)
    g = float(gamma)
    if not (0.0 <= g < 1.0):
        raise ValueError(f"gamma must be in [0, 1), got {gamma!r}")
    dl = _check_prob("delta", delta)
    return max(1, math.ceil(2.0 / ((e / 3.0) * (1.0 - g)) ** 2 * math.log(2.0 * k / dl) - 1e-9))
