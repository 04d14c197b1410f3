"""Active reward learning from critiques (Cui & Niekum, "Active Reward Learning from Critiques",
ICRA 2018), on the feature grids of :mod:`swarm.safety.birl`.

Seed 2 (Niekum). Instead of asking for demonstrations, the robot shows a trajectory and the user
labels each of its ``(s, a)`` pairs good or bad. With ``O(s) = argmax_a Q*(s, a; R)`` the set of
optimal actions, the label model is the softmax of Bayesian IRL with confidence ``alpha``:

    Pr(a in O(s) | R)     = exp(alpha Q*(s, a; R)) / Z(s),   Z(s) = sum_b exp(alpha Q*(s, b; R))
    Pr(a not in O(s) | R) = 1 - exp(alpha Q*(s, a; R)) / Z(s)

so with ``D+`` the pairs labelled good and ``D-`` those labelled bad (for a critic who flips a
label with probability ``eps``, ``label_noise``, each label's probability becomes
``(1 - eps) Pr(y | R) + eps Pr(not y | R)``; ``eps = 0`` is the seed's model)

    log P(D+, D- | R) = sum_{D+} (alpha Q(s, a) - LSE_b alpha Q(s, b))
                      + sum_{D-} (LSE_{b != a} alpha Q(s, b) - LSE_b alpha Q(s, b))

(:func:`critique_log_likelihood`; ``LSE`` is log-sum-exp, so both terms stay finite for any
``alpha``; this is exactly the positive / negative demonstration likelihood of Brown & Niekum's
``FeatureBIRL::calculatePosterior``). :class:`CritiqueBIRL` samples ``P(R | D+, D-, D) ∝
P(D+, D- | R) P(D | R) P(R)`` (``D`` optional demonstrations with the softmax likelihood of
:func:`~swarm.safety.birl.demo_log_likelihood`, confidence ``c``) by the same Metropolis-Hastings
chain as :class:`~swarm.safety.birl.PolicyWalkBIRL` (uniform prior on the L1 sphere, lifted
symmetric Gaussian step, warm-started policy iteration); it *is* a ``PolicyWalkBIRL``, so every
function of :mod:`swarm.safety.active_irl` accepts it.

Expected information gain (the seed's ``G+`` / ``G-``), from posterior samples ``w_1 .. w_N``
with weights ``p_i`` (``1/N`` for an MCMC sample): a label ``y`` on ``(s, a)`` reweights the
samples to ``p'_i = p_i l_i(y) / P(y)`` (importance reweighting; ``l_i(+) = Pr(a in O(s) | w_i)``,
``l_i(-) = 1 - l_i(+)``, ``P(y) = sum_i p_i l_i(y)``), and

    G+(s, a) = P(+) D(Be'_+ || Be),   G-(s, a) = P(-) D(Be'_- || Be),
    D(Be'_y || Be) = sum_i p'_i log(p'_i / p_i) = sum_i p'_i (log l_i(y) - log P(y))

(:func:`critique_gains`; ``G+ + G-`` is the mutual information between the label and the
sample). ``divergence="current_updated"`` uses ``D(Be || Be'_y) = log P(y) - sum_i p_i log
l_i(y)`` instead, the direction of the authors' code (``KNN_KLdivergence(base, good)``).

A trajectory's gain (:func:`trajectory_info_gain`) over its pairs ``x_0 .. x_{n-1}``:

- ``method="predicted"`` (the authors' ``GeneratePathQuery`` in ``Pearl-UTexas/ActiveVaR``,
  ``include/feature_gain.hpp``): ``sum_t discount^t G(x_t | Be_t)``, ``G = G+ + G-``, where
  ``Be_0`` is the current belief and ``Be_{t+1}`` is ``Be_t`` updated with the *predicted*
  label of ``x_t`` (good iff ``P_t(+) > 0.5``), discount 0.9 in their code;
- ``method="joint"``: the exact expected divergence over the ``2^n`` joint label vectors
  ``y``, ``sum_y P(y) D(Be'_y || Be)`` with ``l_i(y) = prod_t l_i(y_t | x_t)`` (labels
  independent given ``R``), i.e. the mutual information between the whole critique and the
  sample; at most :data:`MAX_JOINT_PAIRS` pairs.

The simulated critic (:class:`SimulatedCritic`) labels ``(s, a)`` good iff ``a in O(s)`` under
the true reward (ties within :data:`~swarm.safety.active_irl.TIE_RTOL` are all optimal), each
label flipped with probability ``flip_prob`` by its own generator. :class:`ActiveCritiqueIRL`
runs the rounds: candidate trajectories (:func:`candidate_trajectories`: the evaluation policy's
rollout and rollouts of posterior samples' optimal policies, each from a random start state),
one chosen by ``strategy`` (``"info_gain"``, ``"random"``, or the baseline ``"demo"``: a
demonstration from the state :func:`~swarm.safety.active_irl.select_query` picks), labels of its
not yet labelled pairs, and a refit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from scenarios.mdps.feature_grid import FeatureGrid
from swarm.checks import check_number
from swarm.safety._checks import check_int, check_rng
from swarm.safety.active_irl import (
    EVAL_POLICIES,
    STRATEGIES,
    TIE_RTOL,
    _Post,
    map_policy,
    mean_policy,
    select_query,
)
from swarm.safety.birl import PolicyWalkBIRL, demo_pairs, policy_walk

__all__ = [
    "CRITIQUE_STRATEGIES",
    "DIVERGENCES",
    "MAX_JOINT_PAIRS",
    "TRAJECTORY_GAINS",
    "ActiveCritiqueIRL",
    "CritiqueBIRL",
    "CritiqueGain",
    "SimulatedCritic",
    "candidate_trajectories",
    "critique_gains",
    "critique_label_log_probs",
    "critique_log_likelihood",
    "posterior_q_values",
    "trajectory_info_gain",
]

CRITIQUE_STRATEGIES = ("info_gain", "random", "demo")
"""Query strategies of :class:`ActiveCritiqueIRL`."""
TRAJECTORY_GAINS = ("predicted", "joint")
"""How :func:`trajectory_info_gain` combines a trajectory's pairs."""
DIVERGENCES = ("updated_current", "current_updated")
"""``D(Be' || Be)`` (the seed) or ``D(Be || Be')`` (the authors' code)."""
MAX_JOINT_PAIRS = 12
"""The most pairs ``method="joint"`` enumerates (``2^12`` label vectors)."""

_EMPTY = np.zeros((0, 2), dtype=np.int64)


# ---------------------------------------------------------------- checks


def _check_pairs(name: str, pairs: object, n_states: int, n_actions: int) -> np.ndarray:
    """``(n, 2)`` int64 ``(state, action)`` rows (None: none)."""
    if pairs is None:
        return _EMPTY
    p = np.asarray(pairs)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"{name} must have shape (n, 2) of (state, action) ints, got {p.shape}")
    if p.size == 0:
        return _EMPTY
    if not np.issubdtype(p.dtype, np.integer):
        raise ValueError(f"{name} must be ints, got dtype {p.dtype}")
    for col, what, n in ((0, "states", n_states), (1, "actions", n_actions)):
        lo, hi = int(p[:, col].min()), int(p[:, col].max())
        if lo < 0 or hi >= n:
            raise ValueError(f"{name} {what} must be in [0, {n}), got [{lo}, {hi}]")
    return p.astype(np.int64)


def _check_q(q_values: object, ndim: int | tuple[int, ...], name: str = "q_values") -> np.ndarray:
    q = np.asarray(q_values, dtype=np.float64)
    dims = (ndim,) if isinstance(ndim, int) else ndim
    shape = " or ".join({2: "(S, A)", 3: "(N, S, A)"}[d] for d in dims)
    if q.ndim not in dims or q.shape[-1] < 2 or 0 in q.shape:
        raise ValueError(
            f"{name} must have shape {shape} with at least 2 actions (a bad label needs another "
            f"action), got {q.shape}"
        )
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{name} must be finite, got {int(np.sum(~np.isfinite(q)))} non-finite")
    return q


def _check_grid(grid: object) -> FeatureGrid:
    if not isinstance(grid, FeatureGrid):
        raise ValueError(f"grid must be a FeatureGrid, got {type(grid).__name__}")
    return grid


def _check_starts(start_states: object, grid: FeatureGrid) -> np.ndarray:
    """``(m,)`` distinct int states of ``grid`` (None: its start states)."""
    if start_states is None:
        return grid.start_states
    st = np.asarray(start_states)
    if (
        st.ndim != 1
        or st.size < 1
        or not np.issubdtype(st.dtype, np.integer)
        or st.min() < 0
        or st.max() >= grid.n_states
        or np.unique(st).size != st.size
    ):
        raise ValueError(
            f"start_states must be a non-empty (m,) array of distinct ints in "
            f"[0, {grid.n_states}), got {st.dtype} {st.shape}: {st.tolist()!r}"
        )
    return st.astype(np.int64)


def _check_choice(name: str, value: object, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return str(value)


def _check_unit(name: str, value: object, closed: bool = False) -> float:
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
    v = float(value) if ok else math.nan  # type: ignore[arg-type]
    if not (0.0 < v < 1.0 or (closed and v == 1.0)):
        raise ValueError(
            f"{name} must be a number in (0, {'1]' if closed else '1)'}, got {value!r}"
        )
    return v


def _check_noise(value: object) -> float:
    """A label-noise rate ``eps`` in ``[0, 1/2)`` (at 1/2 a label says nothing)."""
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
    v = float(value) if ok else math.nan  # type: ignore[arg-type]
    if not 0.0 <= v < 0.5:
        raise ValueError(f"label_noise must be a number in [0, 0.5), got {value!r}")
    return v


def _log_weights(weights: object, n: int) -> np.ndarray:
    """Normalized ``log p_i`` ``(n,)`` (None: uniform)."""
    if weights is None:
        return np.full(n, -math.log(n))
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n,):
        raise ValueError(f"weights must have shape {(n,)}, got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0.0) or not w.sum() > 0.0:
        raise ValueError(
            f"weights must be finite, >= 0 and not all 0, got min {float(w.min())!r}, max {float(w.max())!r}"
        )
    with np.errstate(divide="ignore"):
        lw = np.log(w)
    return lw - _lse(lw)


# ---------------------------------------------------------------- the label model


def _lse(x: np.ndarray) -> np.ndarray:
    """``log sum exp`` over the last axis; every row has a finite entry (scipy's ``logsumexp``
    costs ~0.2 ms a call, the chain evaluates the likelihood at every step)."""
    m = x.max(axis=-1)
    return m + np.log(np.exp(x - m[..., None]).sum(axis=-1))


def _scaled_rows(q: np.ndarray, states: np.ndarray, alpha: float) -> np.ndarray:
    """``alpha (Q(s, .) - max_b Q(s, b))``, ``(..., n, A)``: shifting before scaling keeps the
    log-probabilities exact where a large ``alpha`` would make ``alpha Q`` lose digits."""
    rows = q[..., states, :]
    return alpha * (rows - rows.max(axis=-1, keepdims=True))


def _label_log_probs(
    q: np.ndarray, pairs: np.ndarray, alpha: float, eps: float = 0.0
) -> tuple[np.ndarray, ...]:
    aq = _scaled_rows(q, pairs[:, 0], alpha)  # (..., n, A)
    n = pairs.shape[0]
    own = aq[..., np.arange(n), pairs[:, 1]]
    mask = np.arange(q.shape[-1])[None, :] == pairs[:, 1][:, None]  # (n, A)
    log_z = _lse(aq)
    lg, lb = own - log_z, _lse(np.where(mask, -np.inf, aq)) - log_z
    if eps == 0.0:
        return lg, lb
    # a critic who flips a label with probability eps: (1 - eps) P(y) + eps P(not y)
    keep, flip = math.log1p(-eps), math.log(eps)
    return np.logaddexp(keep + lg, flip + lb), np.logaddexp(keep + lb, flip + lg)


def critique_label_log_probs(
    q_values: np.ndarray, pairs: np.ndarray, alpha: float, label_noise: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """``log Pr(label good | R)`` and ``log Pr(label bad | R)`` of each pair, in log space.

    Args:
        q_values: ``(S, A)`` ``Q*(., .; R)``, or ``(N, S, A)`` one per posterior sample;
            ``A >= 2``.
        pairs: ``(n, 2)`` int ``(state, action)``.
        alpha: the label model's confidence, > 0.
        label_noise: ``eps`` in ``[0, 1/2)``: the critic flips a label with this probability,
            so ``Pr(good) = (1 - eps) softmax + eps (1 - softmax)`` (module docstring; 0: the
            seed's model, ``Pr(good) = Pr(a in O(s) | R)``).

    Returns:
        ``(log_good, log_bad)``, each ``(n,)`` (or ``(N, n)``); ``exp`` of the two sums to 1.
    """
    alpha = check_number("alpha", alpha)
    eps = _check_noise(label_noise)
    q = _check_q(q_values, (2, 3))
    p = _check_pairs("pairs", pairs, q.shape[-2], q.shape[-1])
    lg, lb = _label_log_probs(q, p, alpha, eps)
    return lg, lb


def critique_log_likelihood(
    q_values: np.ndarray,
    good: np.ndarray | None,
    bad: np.ndarray | None,
    alpha: float,
    label_noise: float = 0.0,
) -> float:
    """``log P(D+, D- | R)`` (module docstring), each pair counted as often as it appears.

    Args:
        q_values: ``(S, A)`` ``Q*(., .; R)``, ``A >= 2``.
        good: ``(n, 2)`` int pairs labelled good (``D+``; None or ``n = 0``: none).
        bad: ``(m, 2)`` int pairs labelled bad (``D-``).
        alpha: confidence, > 0.
        label_noise: the critic's flip rate ``eps`` in ``[0, 1/2)``
            (:func:`critique_label_log_probs`).
    """
    alpha = check_number("alpha", alpha)
    eps = _check_noise(label_noise)
    q = _check_q(q_values, 2)
    g = _check_pairs("good", good, *q.shape)
    b = _check_pairs("bad", bad, *q.shape)
    return _critique_ll(q, g, b, alpha, eps)


def _critique_ll(
    q: np.ndarray, good: np.ndarray, bad: np.ndarray, alpha: float, eps: float = 0.0
) -> float:
    total = 0.0
    if eps > 0.0:
        if good.shape[0]:
            total += float(_label_log_probs(q, good, alpha, eps)[0].sum())
        if bad.shape[0]:
            total += float(_label_log_probs(q, bad, alpha, eps)[1].sum())
        return total
    if good.shape[0]:
        aq = _scaled_rows(q, good[:, 0], alpha)
        total += float(np.sum(aq[np.arange(good.shape[0]), good[:, 1]] - _lse(aq)))
    if bad.shape[0]:
        total += float(_label_log_probs(q, bad, alpha)[1].sum())
    return total


# ---------------------------------------------------------------- expected information gain


class CritiqueGain(NamedTuple):
    """Per pair ``(n,)``: ``g_plus`` ``G+``, ``g_minus`` ``G-`` and ``p_good`` ``P(+)`` under the
    current (weighted) samples; ``g_plus + g_minus`` is the pair's expected gain."""

    g_plus: np.ndarray
    g_minus: np.ndarray
    p_good: np.ndarray


def _gain(log_w: np.ndarray, log_l: np.ndarray, divergence: str) -> tuple[np.ndarray, np.ndarray]:
    """``(P(y), P(y) D)`` per column of ``log_l (N, m)`` (label likelihoods of ``m`` outcomes)
    under normalized ``log_w (N,)``."""
    joint = log_w[:, None] + log_l  # log p_i l_i(y)
    log_p = _lse(joint.T)  # (m,) log P(y)
    p = np.exp(log_p)
    mass = np.exp(joint)
    if divergence == "updated_current":
        # P(y) sum_i p'_i (log l_i - log P) = sum_i p_i l_i (log l_i - log P)
        g = np.sum(np.where(mass > 0.0, mass * (log_l - log_p[None]), 0.0), axis=0)
    else:
        # P(y) (log P(y) - sum_i p_i log l_i)
        pw = np.exp(log_w)
        g = p * (log_p - np.sum(np.where(pw[:, None] > 0.0, pw[:, None] * log_l, 0.0), axis=0))
    return p, np.maximum(g, 0.0)


def critique_gains(
    q_samples: np.ndarray,
    pairs: np.ndarray,
    alpha: float,
    weights: np.ndarray | None = None,
    divergence: str = "updated_current",
    label_noise: float = 0.0,
) -> CritiqueGain:
    """The seed's ``G+(s, a)`` and ``G-(s, a)`` of each pair, from weighted posterior samples.

    Args:
        q_samples: ``(N, S, A)`` ``Q*(., .; w_i)`` of the samples (:func:`posterior_q_values`).
        pairs: ``(n, 2)`` int ``(state, action)``.
        alpha: the label model's confidence, > 0.
        weights: ``(N,)`` ``p_i >= 0`` (normalized here; None: ``1/N``, an MCMC sample).
        divergence: ``"updated_current"`` (``D(Be' || Be)``, the seed) or ``"current_updated"``.
        label_noise: the critic's flip rate in ``[0, 1/2)`` (:func:`critique_label_log_probs`).

    Returns:
        :class:`CritiqueGain` of ``(n,)`` arrays (nats); ``p_good`` is the probability of the
        label ``good``, flips included.
    """
    alpha = check_number("alpha", alpha)
    eps = _check_noise(label_noise)
    q = _check_q(q_samples, 3, "q_samples")
    p = _check_pairs("pairs", pairs, q.shape[1], q.shape[2])
    divergence = _check_choice("divergence", divergence, DIVERGENCES)
    log_w = _log_weights(weights, q.shape[0])
    lg, lb = _label_log_probs(q, p, alpha, eps)  # (N, n)
    p_good, g_plus = _gain(log_w, lg, divergence)
    _, g_minus = _gain(log_w, lb, divergence)
    return CritiqueGain(g_plus, g_minus, p_good)


def trajectory_info_gain(
    q_samples: np.ndarray,
    pairs: np.ndarray,
    alpha: float,
    weights: np.ndarray | None = None,
    method: str = "predicted",
    discount: float = 0.9,
    divergence: str = "updated_current",
    label_noise: float = 0.0,
) -> float:
    """The expected information gain of critiquing the pairs of one trajectory (module docstring).

    Args:
        q_samples: ``(N, S, A)`` the samples' ``Q*``.
        pairs: ``(n, 2)`` int, in the order shown (``n = 0``: gain 0).
        alpha: confidence, > 0.
        weights: ``(N,)`` the samples' weights (None: uniform).
        method: ``"predicted"`` (the authors': discounted gains under predicted labels) or
            ``"joint"`` (the exact expected divergence over all ``2^n`` label vectors,
            ``n <= MAX_JOINT_PAIRS``).
        discount: ``"predicted"``'s weight ``discount^t`` of the ``t``-th pair, in (0, 1].
        divergence: as :func:`critique_gains`.
        label_noise: the critic's flip rate in ``[0, 1/2)`` (:func:`critique_label_log_probs`).

    Returns:
        The gain in nats (>= 0).
    """
    alpha = check_number("alpha", alpha)
    eps = _check_noise(label_noise)
    q = _check_q(q_samples, 3, "q_samples")
    p = _check_pairs("pairs", pairs, q.shape[1], q.shape[2])
    method = _check_choice("method", method, TRAJECTORY_GAINS)
    discount = _check_unit("discount", discount, closed=True)
    divergence = _check_choice("divergence", divergence, DIVERGENCES)
    log_w = _log_weights(weights, q.shape[0])
    n = p.shape[0]
    if method == "joint" and n > MAX_JOINT_PAIRS:
        raise ValueError(
            f'method "joint" enumerates 2^n label vectors: pairs must number <= '
            f"{MAX_JOINT_PAIRS}, got {n}"
        )
    if n == 0:
        return 0.0
    lg, lb = _label_log_probs(q, p, alpha, eps)  # (N, n)
    return _trajectory_gain(log_w, lg, lb, method, discount, divergence)


def _trajectory_gain(
    log_w: np.ndarray,
    lg: np.ndarray,
    lb: np.ndarray,
    method: str,
    discount: float,
    divergence: str,
) -> float:
    n = lg.shape[1]
    if method == "joint":
        bits = (np.arange(2**n)[:, None] >> np.arange(n)[None, :]) & 1  # (2^n, n), 1 = good
        log_l = lg @ bits.T + lb @ (1 - bits).T  # (N, 2^n)
        return float(_gain(log_w, log_l, divergence)[1].sum())
    total = 0.0
    for t in range(n):
        col = np.stack([lg[:, t], lb[:, t]], axis=1)
        p, g = _gain(log_w, col, divergence)
        total += discount**t * float(g.sum())
        log_w = log_w + (col[:, 0] if p[0] > 0.5 else col[:, 1])
        log_w = log_w - _lse(log_w)
    return total


# ---------------------------------------------------------------- the posterior


class CritiqueBIRL(PolicyWalkBIRL):
    """Posterior samples of ``w`` given critiques (and optional demonstrations) by
    :class:`~swarm.safety.birl.PolicyWalkBIRL`'s Metropolis-Hastings chain.

    The target is ``exp(-|v|_1) P(D+, D- | w) P(D | w)`` with ``w = v / |v|_1``, run by the same
    :func:`~swarm.safety.birl.policy_walk` as ``PolicyWalkBIRL.fit``, so without critiques the
    chain is ``PolicyWalkBIRL``'s, sample for sample (up to round-off in the likelihood, which is
    computed here without scipy's ``logsumexp``).

    Hyperparameters:
        alpha: the critique label model's confidence, > 0.
        c: the demonstrations' softmax confidence, > 0.
        n_samples, step, burn, thin: as :class:`~swarm.safety.birl.PolicyWalkBIRL`.
        label_noise: the critic's flip rate ``eps`` in ``[0, 1/2)``
            (:func:`critique_label_log_probs`; 0: the seed's model). Demonstrations are not
            affected.

    Attributes (after :meth:`fit`): ``PolicyWalkBIRL``'s (``samples_``, ``log_likelihoods_`` the
    total ``log P(D+, D- | w_i) + log P(D | w_i)``, ``optimal_values_``, ``policies_``,
    ``acceptance_rate_``, ``map_weights_``, ``grid_``), and
        q_values_: ``(n_samples, S, A)`` ``Q*(., .; w_i)``.
        good_, bad_, demos_: the ``(n, 2)`` pairs it was fitted on.
    """

    def __init__(
        self,
        alpha: float = 50.0,
        c: float = 50.0,
        n_samples: int = 500,
        step: float = 0.3,
        burn: int = 200,
        thin: int = 4,
        label_noise: float = 0.0,
    ) -> None:
        super().__init__(c=c, n_samples=n_samples, step=step, burn=burn, thin=thin)
        self.alpha = alpha
        self.label_noise = label_noise

    def fit(
        self,
        grid: FeatureGrid,
        demos: np.ndarray | None,
        rng: np.random.Generator,
        good: np.ndarray | None = None,
        bad: np.ndarray | None = None,
    ) -> CritiqueBIRL:
        """Run the chain.

        Args:
            grid: the world (its weights are never used).
            demos: ``(n, 2)`` int demonstrated pairs (None: none).
            rng: the chain's only source of randomness.
            good: ``(n, 2)`` int pairs labelled good (``D+``; None: none).
            bad: ``(m, 2)`` int pairs labelled bad (``D-``; None: none).

        Returns:
            ``self``. With no data at all the samples are the prior's.

        Raises:
            ValueError: a bad hyperparameter, pairs of the wrong shape, dtype or range, ``grid``
                not a ``FeatureGrid``, or ``rng`` not a ``numpy.random.Generator``.
        """
        check_rng(rng)
        _check_grid(grid)
        alpha = check_number("alpha", self.alpha)
        eps = _check_noise(self.label_noise)
        c = check_number("c", self.c)
        n_samples, step, burn, thin = self._chain_params()
        n_s, n_a = grid.n_states, grid.n_actions
        d = _check_pairs("demos", demos, n_s, n_a)
        g = _check_pairs("good", good, n_s, n_a)
        b = _check_pairs("bad", bad, n_s, n_a)

        # the demonstrations' softmax term is a "good" label with confidence c (the same sum as
        # demo_log_likelihood, without scipy's per-call overhead)
        def log_lik(q: np.ndarray) -> float:
            return _critique_ll(q, d, _EMPTY, c) + _critique_ll(q, g, b, alpha, eps)

        chain = policy_walk(
            grid, lambda w, q, pi: log_lik(q), rng, n_samples, step, burn, thin, keep_q=True
        )
        self._store(grid, chain)
        assert chain.q_values is not None  # policy_walk keeps Q with keep_q=True
        self.q_values_: np.ndarray = chain.q_values
        self.good_, self.bad_, self.demos_ = g, b, d
        return self


def posterior_q_values(posterior: PolicyWalkBIRL | np.ndarray, grid: FeatureGrid) -> np.ndarray:
    """``(N, S, A)`` ``Q*(., .; w_i)`` of a fitted chain (cached for :class:`CritiqueBIRL`) or of
    ``(N, k)`` weight samples (solved per distinct optimal policy, as in
    :mod:`swarm.safety.active_irl`)."""
    if isinstance(posterior, CritiqueBIRL) and hasattr(posterior, "q_values_"):
        _Post(posterior, grid)  # same world
        return posterior.q_values_
    return _Post(posterior, grid).optimal_q_values()


# ---------------------------------------------------------------- the critic


class SimulatedCritic:
    """Labels ``(s, a)`` good iff ``a`` is optimal under the true reward, optionally noisy.

    Args:
        grid: the world with the *true* weights.
        flip_prob: each label is flipped with this probability, in [0, 1).
        rng: the flips' own generator (needed when ``flip_prob > 0``).

    Attributes:
        optimal: ``(S, A)`` bool ``a in O(s)``: ``Q*(s, a) >= max_b Q*(s, b) - tol`` with
            ``tol = TIE_RTOL max(1, max |Q*|)`` (ties are all optimal).
        policy: ``(S,)`` an optimal policy (what a demonstrator shows).
        q_values: ``(S, A)`` the true ``Q*``.
        n_labels, n_flipped: labels given so far, and how many of them were flipped.
    """

    def __init__(
        self, grid: FeatureGrid, flip_prob: float = 0.0, rng: np.random.Generator | None = None
    ) -> None:
        _check_grid(grid)
        f = check_number("flip_prob", flip_prob, strict=False)
        if f >= 1.0:
            raise ValueError(f"flip_prob must be in [0, 1), got {flip_prob!r}")
        if f > 0.0:
            check_rng(rng)
        self.grid = grid
        self.flip_prob = f
        self.rng = rng
        _, q, pi = grid.policy_iteration()
        tol = TIE_RTOL * max(1.0, float(np.abs(q).max()))
        self.q_values = q
        self.optimal = q >= q.max(axis=1, keepdims=True) - tol
        self.policy = pi
        self.n_labels = 0
        self.n_flipped = 0

    @property
    def n_states(self) -> int:
        return self.grid.n_states

    def label(self, pairs: np.ndarray) -> np.ndarray:
        """``(n,)`` bool labels (True = good) of ``(n, 2)`` int ``(state, action)`` pairs."""
        p = _check_pairs("pairs", pairs, self.grid.n_states, self.grid.n_actions)
        labels = self.optimal[p[:, 0], p[:, 1]].copy()
        if self.flip_prob > 0.0 and p.shape[0]:
            if self.rng is None:  # __init__ refuses this; flip_prob was raised afterwards
                raise RuntimeError(f"flip_prob is {self.flip_prob!r} but the critic has no rng")
            flip = self.rng.random(int(p.shape[0])) < self.flip_prob
            labels ^= flip
            self.n_flipped += int(flip.sum())
        self.n_labels += p.shape[0]
        return labels

    def error_rate(self, policy: np.ndarray) -> float:
        """Share of states where the deterministic ``(S,)`` policy's action is not optimal."""
        pol = np.asarray(policy)
        if pol.shape != (self.grid.n_states,) or not np.issubdtype(pol.dtype, np.integer):
            raise ValueError(
                f"policy must be ({self.grid.n_states},) int actions, got {pol.dtype} {pol.shape}"
            )
        self.grid.policy_matrix(pol)  # range check
        return float(np.mean(~self.optimal[np.arange(pol.size), pol]))


# ---------------------------------------------------------------- candidates and the loop


def candidate_trajectories(
    posterior: PolicyWalkBIRL,
    grid: FeatureGrid,
    eval_policy: np.ndarray,
    n: int,
    horizon: int,
    rng: np.random.Generator,
    start_states: np.ndarray | None = None,
) -> list[np.ndarray]:
    """``n`` trajectories to show: the first a rollout of ``eval_policy``, the others of the
    optimal policies of distinct random posterior samples (with replacement only when there are
    fewer samples than needed), each from a uniformly random start state.

    Args:
        posterior: a fitted chain (its ``policies_`` are used).
        grid: the world.
        eval_policy: ``(S,)`` int, e.g. the MAP policy.
        n: candidates, >= 1.
        horizon: steps per rollout, >= 1.
        rng: start states, sample choice, and stochastic moves.
        start_states: ``(m,)`` states to start from (None: ``grid.start_states``).

    Returns:
        ``n`` arrays ``(h, 2)`` of the distinct ``(s, a)`` pairs of each rollout, in order of
        first visit (``h <= horizon``).

    Raises:
        ValueError: an unfitted posterior or one of another world, ``n`` or ``horizon`` < 1,
            start states that are not a non-empty array of distinct in-range ints, a bad
            ``eval_policy``, or ``rng`` not a ``numpy.random.Generator``.
    """
    check_rng(rng)
    _check_grid(grid)
    n = check_int("n", n, 1)
    horizon = check_int("horizon", horizon, 1)
    _Post(posterior, grid)  # fitted, same world
    starts = _check_starts(start_states, grid)
    n_post = posterior.policies_.shape[0]
    idx = rng.choice(n_post, size=n - 1, replace=n - 1 > n_post)
    policies = [np.asarray(eval_policy), *posterior.policies_[idx]]
    out = []
    for pol in policies:
        st, ac = grid.rollout(pol, int(starts[rng.integers(starts.size)]), horizon, rng)
        out.append(demo_pairs(st, ac))
    return out


def _new_pairs(pairs: np.ndarray, known: set[tuple[int, int]]) -> np.ndarray:
    keep = [i for i, (s, a) in enumerate(pairs.tolist()) if (s, a) not in known]
    return pairs[keep] if keep else _EMPTY


class ActiveCritiqueIRL:
    """Active reward learning from critiques: each round shows one trajectory, the critic labels
    its not yet labelled pairs, and :class:`CritiqueBIRL` is refitted from scratch.

    Round 0 fits the posterior on ``init_demos``; each of ``n_rounds`` rounds (with
    ``pi_eval`` the MAP or mean reward's optimal policy):

    - ``"info_gain"`` (Cui & Niekum): among :func:`candidate_trajectories` the one of largest
      :func:`trajectory_info_gain` over its new pairs (exact ties broken uniformly by ``rng``);
    - ``"random"``: a uniformly random candidate among those with at least one new pair (any
      candidate when none has);
    - ``"demo"`` (baseline, an action-query learner): a ``horizon``-step demonstration of the
      critic's optimal policy from the state :func:`~swarm.safety.active_irl.select_query`
      picks with ``demo_criterion`` among states with no demonstrated pair yet (ActiveVaR's
      ``"risk"`` by default); its new pairs join the demonstrations (likelihood with ``c``).

    A pair already demonstrated or labelled is not labelled again (a deterministic critic would
    repeat itself); a run ends early when the demo baseline has no state left.

    Hyperparameters:
        strategy: one of :data:`CRITIQUE_STRATEGIES`.
        n_rounds: query rounds, >= 0.
        horizon: steps of each shown trajectory (and of each demonstration), >= 1.
        n_candidates: trajectories scored per round, >= 1.
        alpha: the critique label model's confidence, > 0.
        c: the demonstrations' confidence, > 0 (also ``demo_criterion``'s).
        trajectory_gain: ``"predicted"`` or ``"joint"`` (:func:`trajectory_info_gain`).
        gain_discount: ``"predicted"``'s discount, in (0, 1].
        divergence: one of :data:`DIVERGENCES`.
        eval_policy: ``"map"`` or ``"mean"``.
        demo_criterion: the ``"demo"`` baseline's state criterion, one of
            :data:`swarm.safety.active_irl.STRATEGIES`.
        var_alpha: the VaR quantile of ``demo_criterion="risk"``, in (0, 1).
        n_samples, step, burn, thin: the chain's (:class:`CritiqueBIRL`).
        label_noise: the flip rate the learner assumes of the critic, in ``[0, 1/2)``, in the
            posterior and in the gains (0: the seed's model).

    Attributes (after :meth:`fit`), ``R`` the rounds run:
        policies_: ``(R + 1, S)`` the evaluation policy after round ``0 .. R``.
        queries_: ``R`` arrays ``(h, 2)``: the new pairs labelled (or demonstrated) each round.
        labels_: ``R`` bool arrays: their labels (all True for demonstrations).
        candidate_scores_: ``R`` arrays ``(n_candidates,)``: every candidate's gain (empty for
            ``"demo"``).
        chosen_: ``(R,)`` the chosen candidate's index (-1 for ``"demo"``).
        n_labels_: ``(R + 1,)`` pairs labelled or demonstrated after the initial ones.
        good_, bad_, demos_: ``(n, 2)`` the data of the last posterior.
        acceptance_rates_: ``(R + 1,)`` of each chain.
        birl_: the last fitted :class:`CritiqueBIRL`.
    """

    def __init__(
        self,
        strategy: str = "info_gain",
        n_rounds: int = 10,
        horizon: int = 5,
        n_candidates: int = 8,
        alpha: float = 50.0,
        c: float = 50.0,
        trajectory_gain: str = "predicted",
        gain_discount: float = 0.9,
        divergence: str = "updated_current",
        eval_policy: str = "map",
        demo_criterion: str = "risk",
        var_alpha: float = 0.95,
        n_samples: int = 200,
        step: float = 0.3,
        burn: int = 200,
        thin: int = 2,
        label_noise: float = 0.0,
    ) -> None:
        self.strategy = strategy
        self.n_rounds = n_rounds
        self.horizon = horizon
        self.n_candidates = n_candidates
        self.alpha = alpha
        self.c = c
        self.trajectory_gain = trajectory_gain
        self.gain_discount = gain_discount
        self.divergence = divergence
        self.eval_policy = eval_policy
        self.demo_criterion = demo_criterion
        self.var_alpha = var_alpha
        self.n_samples = n_samples
        self.step = step
        self.burn = burn
        self.thin = thin
        self.label_noise = label_noise

    def _check(self) -> None:
        _check_choice("strategy", self.strategy, CRITIQUE_STRATEGIES)
        check_int("n_rounds", self.n_rounds, 0)
        horizon = check_int("horizon", self.horizon, 1)
        check_int("n_candidates", self.n_candidates, 1)
        for name in ("alpha", "c", "step"):
            check_number(name, getattr(self, name))
        check_int("n_samples", self.n_samples, 1)
        check_int("burn", self.burn, 0)
        check_int("thin", self.thin, 1)
        method = _check_choice("trajectory_gain", self.trajectory_gain, TRAJECTORY_GAINS)
        if method == "joint" and self.strategy != "demo" and horizon > MAX_JOINT_PAIRS:
            raise ValueError(
                f'trajectory_gain "joint" needs horizon <= {MAX_JOINT_PAIRS} (2^horizon label '
                f"vectors), got {horizon}"
            )
        _check_unit("gain_discount", self.gain_discount, closed=True)
        _check_choice("divergence", self.divergence, DIVERGENCES)
        _check_choice("eval_policy", self.eval_policy, EVAL_POLICIES)
        _check_choice("demo_criterion", self.demo_criterion, STRATEGIES)
        _check_unit("var_alpha", self.var_alpha)
        _check_noise(self.label_noise)

    def _make(self) -> CritiqueBIRL:
        return CritiqueBIRL(
            self.alpha,
            self.c,
            self.n_samples,
            self.step,
            self.burn,
            self.thin,
            label_noise=self.label_noise,
        )

    def _pi_eval(self, birl: CritiqueBIRL, grid: FeatureGrid) -> np.ndarray:
        return map_policy(birl, grid) if self.eval_policy == "map" else mean_policy(birl, grid)

    def fit(
        self,
        grid: FeatureGrid,
        critic: SimulatedCritic,
        rng: np.random.Generator,
        init_demos: np.ndarray | None = None,
        start_states: np.ndarray | None = None,
    ) -> ActiveCritiqueIRL:
        """Run the rounds.

        Args:
            grid: the learner's world (dynamics, features, start distribution; never its weights).
            critic: labels pairs (and demonstrates, for ``"demo"``); same number of states.
            rng: the only source of randomness of the learner (chains, candidates, choices).
            init_demos: ``(n, 2)`` int pairs demonstrated before round 1 (None: none).
            start_states: ``(m,)`` distinct states the candidates start from (None:
                ``grid.start_states``).

        Raises:
            ValueError: a bad hyperparameter or argument, before any chain is run.
        """
        check_rng(rng)
        _check_grid(grid)
        self._check()
        if not isinstance(critic, SimulatedCritic):
            raise ValueError(f"critic must be a SimulatedCritic, got {type(critic).__name__}")
        if critic.n_states != grid.n_states or critic.grid.n_actions != grid.n_actions:
            raise ValueError(
                f"critic's world must have the grid's {grid.n_states} states and "
                f"{grid.n_actions} actions, got {critic.n_states} and {critic.grid.n_actions}"
            )
        starts = _check_starts(start_states, grid)
        d0 = _check_pairs("init_demos", init_demos, grid.n_states, grid.n_actions)
        demos = demo_pairs(d0[:, 0], d0[:, 1]) if d0.shape[0] else _EMPTY
        good, bad = _EMPTY, _EMPTY
        known = {(int(s), int(a)) for s, a in demos.tolist()}
        birl = self._make().fit(grid, demos, rng, good, bad)
        policies, queries, labels, scores, chosen = [], [], [], [], []
        n_labels, rates = [0], [birl.acceptance_rate_]
        for r in range(self.n_rounds + 1):
            pi_eval = self._pi_eval(birl, grid)
            policies.append(pi_eval)
            if r == self.n_rounds:
                break
            if self.strategy == "demo":
                remaining = np.setdiff1d(np.arange(grid.n_states), demos[:, 0])
                if remaining.size == 0:
                    break
                s = select_query(
                    self.demo_criterion,
                    birl,
                    grid,
                    rng,
                    pi_eval,
                    remaining,
                    self.var_alpha,
                    self.c,
                )
                st, ac = grid.rollout(critic.policy, s, self.horizon, rng)
                new = _new_pairs(demo_pairs(st, ac), known)
                lab = np.ones(new.shape[0], dtype=bool)
                demos = np.concatenate([demos, new])
                scores.append(np.zeros(0))
                chosen.append(-1)
            else:
                cands = candidate_trajectories(
                    birl, grid, pi_eval, self.n_candidates, self.horizon, rng, starts
                )
                fresh = [_new_pairs(p, known) for p in cands]
                sc = np.array(
                    [
                        trajectory_info_gain(
                            birl.q_values_,
                            p,
                            self.alpha,
                            method=self.trajectory_gain,
                            discount=self.gain_discount,
                            divergence=self.divergence,
                            label_noise=self.label_noise,
                        )
                        for p in fresh
                    ]
                )
                if self.strategy == "info_gain":
                    tol = 1e-12 * max(1.0, float(sc.max()))
                    pool = np.flatnonzero(sc >= sc.max() - tol)
                else:
                    pool = np.flatnonzero([p.shape[0] > 0 for p in fresh])
                    if pool.size == 0:
                        pool = np.arange(len(fresh))
                j = int(pool[rng.integers(pool.size)])
                new = fresh[j]
                lab = critic.label(new)
                good = np.concatenate([good, new[lab]])
                bad = np.concatenate([bad, new[~lab]])
                scores.append(sc)
                chosen.append(j)
            known.update((int(s), int(a)) for s, a in new.tolist())
            queries.append(new)
            labels.append(lab)
            n_labels.append(n_labels[-1] + new.shape[0])
            birl = self._make().fit(grid, demos, rng, good, bad)
            rates.append(birl.acceptance_rate_)
        self.policies_ = np.stack(policies)
        self.queries_ = queries
        self.labels_ = labels
        self.candidate_scores_ = scores
        self.chosen_ = np.array(chosen, dtype=np.int64)
        self.n_labels_ = np.array(n_labels, dtype=np.int64)
        self.good_, self.bad_, self.demos_ = good, bad, demos
        self.acceptance_rates_ = np.array(rates)
        self.birl_ = birl
        return self
