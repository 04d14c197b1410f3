"""Behavior policy search (Hanna, Thomas, Stone & Niekum, ICML 2017): pick the data-collecting policy.

Seed 2, "bad assumption #1": *it is better to collect on-policy data than off-policy data*. For
the importance-sampling estimate ``IS(H, pi) = prod_t pi_e(A_t|S_t) / pi(A_t|S_t) g(H)`` of
``V(pi_e)`` (:mod:`swarm.safety.ope`, horizon ``L``, ``g(H) = sum_{t<L} gamma^t R_t``), on-policy
data (``pi = pi_e``, Monte Carlo) is *not* the lowest-variance choice.

Optimal behavior policy (the seed's claim). With deterministic transitions and positive returns,
the behavior ``pi_b*`` with ``prod_t pi_b*(A_t|.) = g(H) / V(pi_e) prod_t pi_e(A_t|S_t)`` makes
``IS(H, pi_b*) = V(pi_e)`` on every trajectory: zero MSE from one trajectory. It is not a Markov
policy; conditioned on the history ``h_t`` it is

    pi_b*(a | h_t) = pi_e(a | s_t) (c_t + gamma^t q_t(s_t, a)) / (c_t + gamma^t v_t(s_t)),

with ``c_t = sum_{j<t} gamma^j R_j`` the discounted reward so far and ``q_t``, ``v_t`` the
finite-horizon values of ``pi_e`` (:func:`swarm.safety.ope.model_q_values`). The numerator is the
expected return of the prefix ``h_t, a`` under ``pi_e``, the denominator that of ``h_t``; with
deterministic transitions the product over ``t`` telescopes to ``g(H) / v_0(S_0)``, so
``IS(H, pi_b*) = v_0(S_0)``, which is ``V(pi_e)`` when the start state is deterministic (with a
random start the variance left is that of ``v_0(S_0)``, which no behavior policy changes). This
is the seed's "mixture over time-dependent deterministic policies", written as one
history-dependent policy: :func:`optimal_behavior_probs`, :func:`sample_optimal_behavior`. It
needs ``V(pi_e)``, the reward function and deterministic transitions, hence:

Behavior policy gradient (BPG). A tabular softmax behavior ``pi_theta(a|s) = exp(theta[s, a]) /
sum_b exp(theta[s, b])`` (:func:`softmax_policy`) is adapted by gradient descent on the MSE of IS,
``theta_{i+1} = theta_i - alpha d/dtheta MSE[IS(H, theta_i)]``. IS is unbiased for any
``pi_theta > 0``, so ``MSE = E_theta[IS^2] - V(pi_e)^2``, and (the BPG theorem)

    d/dtheta MSE[IS(H, theta)] = E_{H ~ pi_theta}[ -IS(H, theta)^2 sum_{t<L} d/dtheta log pi_theta(A_t|S_t) ]

(``E_theta[IS^2] = sum_H p_e(H)^2 g(H)^2 / p_theta(H)``; differentiate ``1 / p_theta``.) For the
softmax, ``d/dtheta[s, b] log pi_theta(a|s') = 1[s = s'] (1[a = b] - pi_theta(b|s))``. The same
argument for PDIS (``PDIS(H) = sum_t gamma^t w_t R_t``, ``w_t = prod_{j<=t} rho_j``), using that
``E_theta[w_t w_u R_t R_u]`` for ``u <= t`` equals ``E_e[w_u R_t R_u]`` and so depends on ``theta``
only through the first ``u + 1`` actions, gives (derived here; the paper states a PDIS variant
that was not checked against this one verbatim)

    d/dtheta MSE[PDIS(H, theta)] = E_theta[ -sum_{i<L} G_i^2 d/dtheta log pi_theta(A_i|S_i) ],
    G_i = sum_{t>=i} gamma^t w_t R_t,

i.e. a step's score is weighted by the square of the PDIS terms it can still influence (with
``G_i = IS`` for all ``i`` this is the IS formula). :func:`bpg_gradient_samples` returns these
per-trajectory values, :func:`bpg_gradient` their batch mean. They are gradients of the MSE of a
*one-trajectory* estimate; that of an ``n``-trajectory mean is ``1 / n`` of it, same direction.

:func:`behavior_policy_gradient` is the paper's Algorithm 1: start from ``theta_0`` (default
``log pi_e``, on-policy), sample a batch of ``k`` trajectories under ``pi_theta_i``, step
``theta_{i+1} = theta_i - alpha * mean_batch(g)``, keep every trajectory; the estimate is the mean
of all IS values collected (each is unbiased given the behavior that produced it, so the mean is
unbiased too, although later behaviors depend on earlier data).

:func:`exact_mse` computes ``MSE[IS]`` or ``MSE[PDIS]`` of a stationary behavior exactly by a
backward recursion over the horizon (no enumeration), for checks and measurements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm.safety._checks import check_int
from swarm.safety.ope import (
    TabularMDP,
    Trajectories,
    check_policy,
    check_support,
    cumulative_weights,
    is_samples,
    model_q_values,
    pdis_samples,
    policy_value,
    sample_trajectories,
)

__all__ = [
    "BPG_ESTIMATORS",
    "BPGResult",
    "behavior_policy_gradient",
    "bpg_gradient",
    "bpg_gradient_samples",
    "exact_mse",
    "log_softmax_grad",
    "optimal_behavior_probs",
    "sample_optimal_behavior",
    "softmax_policy",
    "theta_from_policy",
]

BPG_ESTIMATORS = ("is", "pdis")
"""Estimators whose MSE gradient is implemented."""

_MATCH_ATOL = 1e-9


def _check_estimator(estimator: str) -> str:
    if estimator not in BPG_ESTIMATORS:
        raise ValueError(f"estimator must be one of {BPG_ESTIMATORS}, got {estimator!r}")
    return estimator


def _check_theta(theta: np.ndarray, shape: tuple[int, int] | None = None) -> np.ndarray:
    th = np.asarray(theta, dtype=np.float64)
    if th.ndim != 2 or th.shape[0] < 1 or th.shape[1] < 1:
        raise ValueError(f"theta must have shape (S, A) with S, A >= 1, got {th.shape}")
    if shape is not None and th.shape != shape:
        raise ValueError(f"theta must have shape {shape}, got {th.shape}")
    if not np.all(np.isfinite(th)):
        bad = tuple(int(v) for v in np.argwhere(~np.isfinite(th))[0])
        raise ValueError(f"theta must be finite, got {float(th[bad])!r} at (state, action) {bad}")
    return th


# ---------------------------------------------------------------- parameterization


def softmax_policy(theta: np.ndarray) -> np.ndarray:
    """The tabular softmax policy ``pi_theta(a|s) = exp(theta[s, a]) / sum_b exp(theta[s, b])``.

    Args:
        theta: ``(S, A)`` finite parameters.

    Returns:
        ``(S, A)`` float64 action probabilities, rows summing to 1.
    """
    th = _check_theta(theta)
    z = np.exp(th - th.max(axis=1, keepdims=True))
    return z / z.sum(axis=1, keepdims=True)


def theta_from_policy(policy: np.ndarray) -> np.ndarray:
    """Parameters ``theta = log pi`` with ``softmax_policy(theta) == pi``.

    Args:
        policy: ``(S, A)`` probabilities, every entry > 0 (a softmax never gives 0).

    Raises:
        ValueError: on a policy that is not a distribution per row, or has a 0 (named).
    """
    pol = np.asarray(policy)
    if pol.ndim != 2:
        raise ValueError(f"policy must have shape (S, A), got {pol.shape}")
    pi = check_policy(pol, pol.shape[0], pol.shape[1], "policy")
    zero = np.argwhere(pi <= 0.0)
    if zero.size:
        s, a = (int(v) for v in zero[0])
        raise ValueError(
            f"a softmax policy has every probability > 0, but policy[{s}, {a}] = 0; mix it with "
            "the uniform policy or pass theta0 explicitly"
        )
    return np.log(pi)


def _check_indices(states: np.ndarray, actions: np.ndarray, n_s: int, n_a: int) -> None:
    """States in ``[0, n_s)`` and actions in ``[0, n_a)``, as integers."""
    for name, arr, n in (("states", states, n_s), ("actions", actions, n_a)):
        if arr.size and not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"{name} must be integers, got dtype {arr.dtype}")
        if arr.size and (arr.min() < 0 or arr.max() >= n):
            raise ValueError(f"{name} must be in [0, {n}), got [{arr.min()}, {arr.max()}]")


def log_softmax_grad(theta: np.ndarray, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Scores ``d/dtheta log pi_theta(A|S)`` of the softmax, one ``(S, A)`` array per pair.

    Args:
        theta: ``(S, A)``.
        states: int array of any shape ``B``.
        actions: int array of shape ``B``.

    Returns:
        ``B + (S, A)``: row ``S`` holds ``onehot(A) - pi_theta(.|S)``, the other rows 0.
    """
    pi = softmax_policy(theta)
    st, ac = np.asarray(states), np.asarray(actions)
    if st.shape != ac.shape:
        raise ValueError(f"states and actions must have the same shape, got {st.shape}, {ac.shape}")
    _check_indices(st, ac, *pi.shape)
    out = np.zeros(st.shape + pi.shape)
    flat = out.reshape(-1, *pi.shape)
    idx = np.arange(flat.shape[0])
    s, a = st.reshape(-1), ac.reshape(-1)
    flat[idx, s, :] = -pi[s]
    flat[idx, s, a] += 1.0
    return out


# ---------------------------------------------------------------- the BPG gradient


def _check_data_theta(data: Trajectories, theta: np.ndarray) -> np.ndarray:
    th = _check_theta(theta)
    if data.states.max() >= th.shape[0] or data.actions.max() >= th.shape[1]:
        raise ValueError(
            f"theta has shape {th.shape} but the data has states up to {data.states.max()} and "
            f"actions up to {data.actions.max()}"
        )
    pi = softmax_policy(th)
    recorded = pi[data.states, data.actions]
    bad = np.argwhere(np.abs(recorded - data.behavior_probs) > _MATCH_ATOL)
    if bad.size:
        i, t = (int(v) for v in bad[0])
        raise ValueError(
            "the BPG gradient needs trajectories sampled under pi_theta: behavior_probs"
            f"[{i}, {t}] = {float(data.behavior_probs[i, t])!r} but pi_theta gives "
            f"{float(recorded[i, t])!r} for state {data.states[i, t]}, action "
            f"{data.actions[i, t]}"
        )
    return th


def _score_coefficients(data: Trajectories, target: np.ndarray, estimator: str) -> np.ndarray:
    """``(n, L)`` coefficient ``c_t`` of each step's score in the per-trajectory gradient."""
    if estimator == "is":
        x = is_samples(data, target)
        return np.repeat(-(x**2)[:, None], data.horizon, axis=1)
    terms = cumulative_weights(data, target) * data.rewards * data.discounts  # gamma^t w_t R_t
    tails = np.cumsum(terms[:, ::-1], axis=1)[:, ::-1]  # G_i = sum_{t >= i}
    return -(tails**2)


def bpg_gradient_samples(
    data: Trajectories, theta: np.ndarray, target: np.ndarray, estimator: str = "is"
) -> np.ndarray:
    """Per-trajectory unbiased estimates of ``d/dtheta MSE[estimator(H, theta)]``.

    IS: ``-IS(H, theta)^2 sum_t d/dtheta log pi_theta(A_t|S_t)``; PDIS:
    ``-sum_i G_i^2 d/dtheta log pi_theta(A_i|S_i)`` with ``G_i = sum_{t>=i} gamma^t w_t R_t``
    (module docstring).

    Args:
        data: ``n`` trajectories sampled under ``softmax_policy(theta)`` (checked against
            ``data.behavior_probs``).
        theta: ``(S, A)`` behavior parameters.
        target: ``(S, A)`` (or ``(S,)`` int) evaluation policy ``pi_e``.
        estimator: ``"is"`` or ``"pdis"``.

    Returns:
        ``(n, S, A)`` float64; their mean estimates the gradient of the one-trajectory MSE.

    Raises:
        ValueError: on an unknown estimator, a ``theta`` of the wrong shape or not finite, data
            not sampled under ``pi_theta``, or an invalid target.
    """
    _check_estimator(estimator)
    th = _check_data_theta(data, theta)
    pi_e = check_policy(target, th.shape[0], th.shape[1], "target")
    coef = _score_coefficients(data, pi_e, estimator)  # (n, L)
    pi = softmax_policy(th)
    n, horizon = data.states.shape
    out = np.zeros((n,) + th.shape)
    rows = np.repeat(np.arange(n), horizon)
    s, a, c = data.states.reshape(-1), data.actions.reshape(-1), coef.reshape(-1)
    np.add.at(out, (rows, s, a), c)
    np.add.at(out, (rows, s), -c[:, None] * pi[s])
    return out


def bpg_gradient(
    data: Trajectories, theta: np.ndarray, target: np.ndarray, estimator: str = "is"
) -> np.ndarray:
    """``(S, A)`` BPG estimate of ``d/dtheta MSE``: the mean of :func:`bpg_gradient_samples`."""
    return bpg_gradient_samples(data, theta, target, estimator).mean(axis=0)


# ---------------------------------------------------------------- exact MSE


def exact_mse(
    mdp: TabularMDP,
    target: np.ndarray,
    behavior: np.ndarray,
    horizon: int,
    estimator: str = "is",
) -> float:
    """Exact MSE (= variance) of the one-trajectory IS or PDIS estimate of ``V(pi_e)``.

    ``MSE = E_b[X^2] - V(pi_e)^2``, ``E_b[X^2]`` by backward recursion with the per-step kernel
    ``k(s, a) = pi_e(a|s)^2 / pi_b(a|s)`` (``E_b[rho^2 f] = sum_a k f``):

    - IS, ``X = W_0 G_0`` with ``W_i = prod_{j>=i} rho_j``, ``G_i = sum_{j>=i} gamma^{j-i} R_j``:
      ``M^k_i(s) = E[W_i^2 G_i^k | S_i = s]`` for ``k = 0, 1, 2``,
      ``M^0_i = sum_a k P M^0_{i+1}``, ``M^1_i = sum_a k (r P M^0_{i+1} + gamma P M^1_{i+1})``,
      ``M^2_i = sum_a k (r^2 P M^0_{i+1} + 2 gamma r P M^1_{i+1} + gamma^2 P M^2_{i+1})``,
      ``M^0_L = 1``, ``M^1_L = M^2_L = 0``;
    - PDIS, ``X_i = rho_i (R_i + gamma X_{i+1})``, ``X_L = 0``, ``E[X_{i+1} | s'] = v_{i+1}(s')``:
      ``m_i(s) = E[X_i^2 | S_i = s] = sum_a k (r^2 + 2 gamma r P v_{i+1} + gamma^2 P m_{i+1})``.

    Args:
        mdp: the MDP.
        target: ``(S, A)`` or ``(S,)`` int evaluation policy.
        behavior: ``(S, A)`` or ``(S,)`` int stationary behavior policy, with
            ``pi_b > 0`` wherever ``pi_e > 0``.
        horizon: ``L``.
        estimator: ``"is"`` or ``"pdis"``.

    Returns:
        The MSE of the estimate from one trajectory (``n`` trajectories: divide by ``n``).
    """
    _check_estimator(estimator)
    horizon = check_int("horizon", horizon, 1)
    pi_e = check_policy(target, mdp.n_states, mdp.n_actions, "target")
    pi_b = check_policy(behavior, mdp.n_states, mdp.n_actions, "behavior")
    check_support(pi_e, pi_b)
    k = np.divide(pi_e**2, pi_b, out=np.zeros_like(pi_e), where=pi_e > 0.0)
    r, p, g = mdp.rewards, mdp.transitions, mdp.gamma
    if estimator == "is":
        m0, m1, m2 = np.ones(mdp.n_states), np.zeros(mdp.n_states), np.zeros(mdp.n_states)
        for _ in range(horizon):
            p0, p1, p2 = p @ m0, p @ m1, p @ m2  # (S, A)
            m0, m1, m2 = (
                np.einsum("sa,sa->s", k, p0),
                np.einsum("sa,sa->s", k, r * p0 + g * p1),
                np.einsum("sa,sa->s", k, r**2 * p0 + 2.0 * g * r * p1 + g**2 * p2),
            )
        second = float(mdp.start @ m2)
    else:
        q = model_q_values(mdp, pi_e, horizon)
        v = np.einsum("sa,tsa->ts", pi_e, q)  # (L, S)
        m = np.zeros(mdp.n_states)
        for t in range(horizon - 1, -1, -1):
            pv = p @ v[t + 1] if t + 1 < horizon else np.zeros_like(r)
            m = np.einsum("sa,sa->s", k, r**2 + 2.0 * g * r * pv + g**2 * (p @ m))
        second = float(mdp.start @ m)
    if not math.isfinite(second):
        low = float(pi_b[pi_e > 0.0].min())
        raise ValueError(
            f"the {estimator.upper()} second moment overflows to {second}: the behavior policy "
            f"gives {low:.3g} to an action the target takes (e.g. a behavior policy gradient "
            "step size too large for the returns' scale); expected a behavior policy whose "
            "importance ratios stay finite over the horizon"
        )
    value = policy_value(mdp, pi_e, horizon)
    return max(second - value**2, 0.0)  # >= 0 up to round-off


# ---------------------------------------------------------------- the BPG loop


@dataclass(frozen=True)
class BPGResult:
    """History of :func:`behavior_policy_gradient`.

    Attributes:
        thetas: ``(I + 1, S, A)``; ``thetas[i]`` produced batch ``i``, ``thetas[I]`` is final.
        samples: ``(I, k)`` per-trajectory estimates (IS or PDIS values) of batch ``i``.
        mse: ``(I + 1,)`` exact one-trajectory MSE of each ``pi_theta_i`` (:func:`exact_mse`),
            or None when not tracked.
        estimator: ``"is"`` or ``"pdis"``.
    """

    thetas: np.ndarray
    samples: np.ndarray
    mse: np.ndarray | None
    estimator: str

    @property
    def theta(self) -> np.ndarray:
        """``(S, A)`` final parameters."""
        return self.thetas[-1]

    @property
    def behavior_policies(self) -> np.ndarray:
        """``(I + 1, S, A)`` ``softmax_policy`` of every ``theta_i``."""
        z = np.exp(self.thetas - self.thetas.max(axis=2, keepdims=True))
        return z / z.sum(axis=2, keepdims=True)

    @property
    def batch_estimates(self) -> np.ndarray:
        """``(I,)`` the estimate of each batch alone."""
        return self.samples.mean(axis=1)

    @property
    def running_estimates(self) -> np.ndarray:
        """``(I,)`` the estimate from all trajectories of batches ``0 .. i`` (Algorithm 1)."""
        k = self.samples.shape[1]
        return np.cumsum(self.samples.sum(axis=1)) / (k * np.arange(1, self.samples.shape[0] + 1))

    @property
    def estimate(self) -> float:
        """The final estimate: the mean over every trajectory collected."""
        return float(self.samples.mean())


def behavior_policy_gradient(
    mdp: TabularMDP,
    target: np.ndarray,
    horizon: int,
    rng: np.random.Generator,
    *,
    step_size: float,
    iterations: int,
    batch_size: int,
    theta0: np.ndarray | None = None,
    estimator: str = "is",
    track_mse: bool = True,
) -> BPGResult:
    """Behavior policy gradient (Hanna et al. 2017, Algorithm 1) on a tabular MDP.

    For ``i = 0 .. iterations - 1``: sample ``batch_size`` trajectories of ``horizon`` steps
    under ``pi_theta_i`` (:func:`swarm.safety.ope.sample_trajectories`), record their estimator
    values, and step ``theta_{i+1} = theta_i - step_size * bpg_gradient(batch, theta_i)``.

    Args:
        mdp: the MDP (sampled; its model is used only when ``track_mse``).
        target: ``(S, A)`` evaluation policy ``pi_e``.
        horizon: ``L``.
        rng: the only source of randomness.
        step_size: ``alpha > 0``.
        iterations: number of batches ``I >= 1``.
        batch_size: trajectories per batch ``k >= 1``.
        theta0: ``(S, A)`` initial parameters; None means ``theta_from_policy(target)``
            (on-policy, needs ``pi_e > 0`` everywhere).
        estimator: ``"is"`` or ``"pdis"`` (values recorded and MSE descended).
        track_mse: compute :func:`exact_mse` of every ``pi_theta_i`` (cheap on small MDPs).

    Raises:
        ValueError: on a bad step size, count, estimator, target or ``theta0``.
    """
    _check_estimator(estimator)
    horizon = check_int("horizon", horizon, 1)
    iterations = check_int("iterations", iterations, 1)
    batch_size = check_int("batch_size", batch_size, 1)
    alpha = float(step_size)
    if not (np.isfinite(alpha) and alpha > 0.0):
        raise ValueError(f"step_size must be finite and > 0, got {step_size!r}")
    pi_e = check_policy(target, mdp.n_states, mdp.n_actions, "target")
    shape = (mdp.n_states, mdp.n_actions)
    theta = theta_from_policy(pi_e) if theta0 is None else _check_theta(theta0, shape).copy()
    values = is_samples if estimator == "is" else pdis_samples
    thetas = np.empty((iterations + 1,) + shape)
    samples = np.empty((iterations, batch_size))
    mse = np.empty(iterations + 1) if track_mse else None
    for i in range(iterations):
        thetas[i] = theta
        pi = softmax_policy(theta)
        if mse is not None:
            mse[i] = exact_mse(mdp, pi_e, pi, horizon, estimator)
        data = sample_trajectories(mdp, pi, batch_size, horizon, rng)
        samples[i] = values(data, pi_e)
        theta = theta - alpha * bpg_gradient(data, theta, pi_e, estimator)
        if not np.all(np.isfinite(theta)):
            raise ValueError(
                f"theta diverged at iteration {i} (step_size={alpha!r} too large for these "
                "importance weights)"
            )
    thetas[iterations] = theta
    if mse is not None:
        mse[iterations] = exact_mse(mdp, pi_e, softmax_policy(theta), horizon, estimator)
    return BPGResult(thetas, samples, mse, estimator)


# ---------------------------------------------------------------- the optimal behavior policy


def _deterministic_successors(mdp: TabularMDP) -> np.ndarray:
    p = mdp.transitions
    one_hot = np.isclose(p.max(axis=2), 1.0, rtol=0.0, atol=_MATCH_ATOL)
    if not np.all(one_hot):
        s, a = (int(v) for v in np.argwhere(~one_hot)[0])
        raise ValueError(
            "the zero-variance behavior policy needs deterministic transitions: P[s, a] must be "
            f"one-hot, but P[{s}, {a}] has max {float(p[s, a].max())!r}"
        )
    return np.argmax(p, axis=2)


def _check_optimal_inputs(mdp: TabularMDP, target: np.ndarray, horizon: int) -> tuple:
    horizon = check_int("horizon", horizon, 1)
    pi_e = check_policy(target, mdp.n_states, mdp.n_actions, "target")
    nxt = _deterministic_successors(mdp)
    if np.any(mdp.rewards < 0.0):
        s, a = (int(v) for v in np.argwhere(mdp.rewards < 0.0)[0])
        raise ValueError(
            f"the zero-variance behavior policy needs rewards >= 0 (positive returns), got "
            f"r[{s}, {a}] = {float(mdp.rewards[s, a])!r}"
        )
    q = model_q_values(mdp, pi_e, horizon)  # (L, S, A)
    v0 = np.einsum("sa,sa->s", pi_e, q[0])
    starts = np.flatnonzero(mdp.start > 0.0)
    if np.any(v0[starts] <= 0.0):
        s = int(starts[np.argmax(v0[starts] <= 0.0)])
        raise ValueError(
            "the zero-variance behavior policy needs a positive expected return from every start "
            f"state, got v_0({s}) = {float(v0[s])!r}"
        )
    return horizon, pi_e, nxt, q


def _optimal_step(
    pi_e: np.ndarray, q_t: np.ndarray, s: np.ndarray, c: np.ndarray, discount: float
) -> np.ndarray:
    """``(n, A)`` ``pi_b*(. | h_t)`` for states ``s (n,)`` and rewards so far ``c (n,)``."""
    num = pi_e[s] * (c[:, None] + discount * q_t[s])
    return num / num.sum(axis=1, keepdims=True)


def optimal_behavior_probs(
    mdp: TabularMDP,
    target: np.ndarray,
    states: np.ndarray,
    actions: np.ndarray,
) -> np.ndarray:
    """``pi_b*(A_t | h_t)`` of the zero-variance behavior policy along given trajectories.

    ``pi_b*(a | h_t) = pi_e(a|s_t) (c_t + gamma^t q_t(s_t, a)) / (c_t + gamma^t v_t(s_t))``,
    ``c_t = sum_{j<t} gamma^j r(S_j, A_j)`` (module docstring); the horizon is ``L``.

    Args:
        mdp: an MDP with deterministic transitions and rewards >= 0.
        target: ``(S, A)`` or ``(S,)`` int evaluation policy.
        states: ``(n, L)`` int.
        actions: ``(n, L)`` int.

    Returns:
        ``(n, L)`` float64 probabilities (0 on an action that ``pi_b*`` never takes).
    """
    st, ac = np.asarray(states), np.asarray(actions)
    if st.ndim != 2 or st.shape != ac.shape:
        raise ValueError(
            f"states and actions must both have shape (n, L), got {st.shape} and {ac.shape}"
        )
    horizon, pi_e, _, q = _check_optimal_inputs(mdp, target, st.shape[1])
    _check_indices(st, ac, *pi_e.shape)
    n = st.shape[0]
    out = np.empty(st.shape)
    c = np.zeros(n)
    for t in range(horizon):
        probs = _optimal_step(pi_e, q[t], st[:, t], c, mdp.gamma**t)
        out[:, t] = probs[np.arange(n), ac[:, t]]
        c = c + mdp.gamma**t * mdp.rewards[st[:, t], ac[:, t]]
    return out


def sample_optimal_behavior(
    mdp: TabularMDP,
    target: np.ndarray,
    n: int,
    horizon: int,
    rng: np.random.Generator,
) -> Trajectories:
    """Sample ``n`` trajectories under the zero-variance behavior policy ``pi_b*``.

    Args:
        mdp: an MDP with deterministic transitions, rewards >= 0 and ``v_0 > 0`` on every start
            state.
        target: ``(S, A)`` or ``(S,)`` int evaluation policy ``pi_e``.
        n: trajectories.
        horizon: ``L``.
        rng: randomness.

    Returns:
        :class:`~swarm.safety.ope.Trajectories` with ``behavior_probs = pi_b*(A_t|h_t)`` and
        ``behavior_policy=None`` (``pi_b*`` is history-dependent). Its
        :func:`~swarm.safety.ope.is_samples` are all ``v_0(S_0)`` (``V(pi_e)`` for a deterministic
        start).

    Raises:
        ValueError: on stochastic transitions, a negative reward, a start state with
            ``v_0 <= 0``, or bad counts.
    """
    n = check_int("n", n, 1)
    horizon, pi_e, nxt, q = _check_optimal_inputs(mdp, target, horizon)
    states = np.empty((n, horizon), dtype=np.int64)
    actions = np.empty((n, horizon), dtype=np.int64)
    probs = np.empty((n, horizon))
    s = rng.choice(mdp.n_states, size=n, p=mdp.start)
    c = np.zeros(n)
    for t in range(horizon):
        p_t = _optimal_step(pi_e, q[t], s, c, mdp.gamma**t)
        cdf = np.cumsum(p_t, axis=1)
        a = np.minimum((cdf <= rng.random((n, 1)) * cdf[:, -1:]).sum(axis=1), mdp.n_actions - 1)
        # never an action of probability 0: move to the last one with mass if round-off hit one
        zero = p_t[np.arange(n), a] <= 0.0
        if np.any(zero):
            last = mdp.n_actions - 1 - np.argmax((p_t > 0.0)[:, ::-1], axis=1)
            a = np.where(zero, last, a)
        states[:, t], actions[:, t], probs[:, t] = s, a, p_t[np.arange(n), a]
        c = c + mdp.gamma**t * mdp.rewards[s, a]
        s = nxt[s, a]
    return Trajectories(states, actions, mdp.rewards[states, actions], probs, mdp.gamma)
