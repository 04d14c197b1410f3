"""A safe-improvement gate: deploy a candidate policy only if a lower bound beats the baseline.

Seed 2, "Safe policy improvement: ensure that expected performance improves monotonically at every
learning step with high confidence", in the style of HCPI (Thomas, Theocharous & Ghavamzadeh,
"High confidence policy improvement", ICML 2015):

1. Split the behavior data ``D`` (by a random permutation) into ``D_select`` and ``D_safety``
   when a *search* proposes the candidate; with a fixed candidate every trajectory goes to the
   safety test (nothing was chosen by looking at the data).
2. Candidate selection on ``D_select``: a callable ``search(D_select) -> policy``, or a list of
   policies scored as in HCPI: the estimate, and a *predicted* lower bound for ``|D_safety|``
   samples, ``mean - 2 t_{1-delta, m-1} s / sqrt(m)`` with ``m = |D_safety|`` (HCPI's doubled
   width, against over-fitting the selection data). The prediction uses the Student-t form
   whatever ``bound`` the safety test uses (HCPI does the same with its t-based variant): it only
   ranks candidates, so it does not affect the guarantee. Among the candidates predicted to pass,
   the one with the highest estimate; if none, the one with the highest predicted bound.
3. Safety test on ``D_safety``: the per-trajectory values of an unbiased estimator (IS or PDIS)
   and a ``(1 - delta)`` lower bound (:mod:`swarm.safety.bounds`). Deploy iff the bound is
   finite and strictly greater than ``rho_b``; in every other case (too few trajectories, a bound
   that does not beat ``rho_b``, a NaN) the decision is *not* to deploy.

If every step reward lies in ``[r_min, r_max]``, the samples are computed on ``R_t - r_min >= 0``
(importance weights have mean 1, so this shifts the target's value by ``r_min sum_t gamma^t``) and
the shift is added back: Thomas's bound needs non-negative samples, Chernoff-Hoeffding needs a
range, ``[0, (r_max - r_min) rho_max^L sum_t gamma^t]`` for IS and
``[0, (r_max - r_min) sum_t gamma^t rho_max^{t+1}]`` for PDIS, with ``rho_max`` the largest
ratio ``pi_e / pi_b`` (so it needs the behavior policy).

With an exact bound (``thomas``, ``ch``) and a fixed candidate, the probability of deploying a
policy whose true value is ``<= rho_b`` is at most ``delta``; with a search the same holds because
the safety data was not used to choose.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import t as student_t

from swarm.safety._checks import check_delta, check_rng
from swarm.safety.bounds import (
    bca_lower_bound,
    chernoff_hoeffding_lower_bound,
    student_t_lower_bound,
    thomas_lower_bound,
)
from swarm.safety.ope import (
    Trajectories,
    check_policy,
    is_samples,
    max_importance_ratio,
    pdis_samples,
)

__all__ = ["GATE_BOUNDS", "GATE_ESTIMATORS", "SafetyDecision", "safe_improvement"]

GATE_ESTIMATORS = ("is", "pdis")
"""Unbiased per-trajectory estimators the gate can use."""
GATE_BOUNDS = ("thomas", "ch", "t", "bca")
"""Lower bounds the gate can use: exact ``thomas`` and ``ch``, approximate ``t`` and ``bca``."""


@dataclass(frozen=True)
class SafetyDecision:
    """The outcome of :func:`safe_improvement`.

    Attributes:
        deploy: True only if ``lower_bound > baseline``.
        policy: ``(S, A)`` the candidate that was tested.
        lower_bound: the ``(1 - delta)`` lower bound on its value from ``D_safety`` (``-inf``
            when there were too few trajectories to compute one).
        estimate: the unbiased estimate of its value from ``D_safety`` (NaN if ``D_safety`` is
            empty).
        baseline: ``rho_b``, the performance to beat.
        delta: the failure probability.
        n_selection: trajectories used to choose the candidate (0 for a fixed candidate).
        n_safety: trajectories used by the safety test.
        estimator: ``"is"`` or ``"pdis"``.
        bound: the bound's name.
        reason: one line saying why it was (not) deployed.
    """

    deploy: bool
    policy: np.ndarray
    lower_bound: float
    estimate: float
    baseline: float
    delta: float
    n_selection: int
    n_safety: int
    estimator: str
    bound: str
    reason: str

    @property
    def n_samples(self) -> int:
        """All trajectories used, ``n_selection + n_safety``."""
        return self.n_selection + self.n_safety


_MIN_SAFETY = {"thomas": 4, "ch": 1, "t": 2, "bca": 2}


def _samples(
    data: Trajectories, policy: np.ndarray, estimator: str, r_min: float
) -> tuple[np.ndarray, float]:
    """Per-trajectory values on shifted rewards ``R - r_min``, and the shift of the value."""
    shifted = Trajectories(
        data.states,
        data.actions,
        data.rewards - r_min,
        data.behavior_probs,
        data.gamma,
        data.behavior_policy,
    )
    fn = is_samples if estimator == "is" else pdis_samples
    return fn(shifted, policy), r_min * float(data.discounts.sum())


def _bound(
    samples: np.ndarray, bound: str, delta: float, upper: float, rng: np.random.Generator
) -> float:
    if bound == "thomas":
        return thomas_lower_bound(samples, delta, lower=0.0)
    if bound == "ch":
        # a range of width 0 (r_max == r_min): every sample is 0 and so is the mean
        return chernoff_hoeffding_lower_bound(samples, delta, 0.0, max(upper, 1e-300))
    if bound == "t":
        return student_t_lower_bound(samples, delta)
    return bca_lower_bound(samples, delta, rng)


def _select(
    data: Trajectories,
    search: Callable[[Trajectories], np.ndarray] | Sequence[np.ndarray],
    n_safety: int,
    delta: float,
    baseline: float,
    estimator: str,
    r_min: float,
) -> np.ndarray:
    if callable(search):
        return np.asarray(search(data))
    candidates = list(search)
    if not candidates:
        raise ValueError("search must be a callable or a non-empty sequence of policies, got []")
    if data.n < 2 or n_safety < 2:
        return np.asarray(candidates[0])
    width = 2.0 * float(student_t.ppf(1.0 - delta, n_safety - 1)) / math.sqrt(n_safety)
    estimates = np.empty(len(candidates))
    predicted = np.empty(len(candidates))
    for k, cand in enumerate(candidates):
        x, shift = _samples(data, np.asarray(cand), estimator, r_min)
        estimates[k] = float(x.mean()) + shift
        predicted[k] = estimates[k] - width * float(x.std(ddof=1))
    passing = predicted > baseline
    if np.any(passing):
        k_best = int(np.argmax(np.where(passing, estimates, -np.inf)))
    else:
        k_best = int(np.argmax(predicted))
    return np.asarray(candidates[k_best])


def safe_improvement(
    data: Trajectories,
    baseline: float,
    delta: float,
    rng: np.random.Generator,
    *,
    candidate: np.ndarray | None = None,
    search: Callable[[Trajectories], np.ndarray] | Sequence[np.ndarray] | None = None,
    reward_range: tuple[float, float] | None = None,
    estimator: str = "pdis",
    bound: str = "thomas",
    selection_fraction: float = 0.4,
) -> SafetyDecision:
    """Decide whether to deploy a candidate policy in place of the behavior policy.

    Args:
        data: trajectories of the current (behavior) policy.
        baseline: ``rho_b``, the performance the candidate must beat (e.g. the behavior policy's
            value, known or itself lower-bounded).
        delta: failure probability in ``(0, 1)``.
        rng: generator for the split and the bootstrap.
        candidate: ``(S, A)`` a fixed candidate; exactly one of ``candidate`` and ``search``.
        search: a callable ``D_select -> (S, A) policy`` or a sequence of ``(S, A)`` policies,
            chosen on ``D_select``.
        reward_range: ``(r_min, r_max)`` bounding every step reward; required for ``thomas``
            and ``ch``, optional for ``t`` and ``bca`` (then no shift).
        estimator: ``"is"`` or ``"pdis"``.
        bound: ``"thomas"``, ``"ch"``, ``"t"`` or ``"bca"``.
        selection_fraction: share of trajectories for ``D_select`` when ``search`` is given.

    Returns:
        A :class:`SafetyDecision`; ``deploy`` is False unless the bound beats ``baseline``.

    Raises:
        ValueError: on bad arguments (both or neither of ``candidate``/``search``, unknown names,
            a reward outside ``reward_range``, a candidate with mass where the behavior has
            none, ``ch`` without ``data.behavior_policy``).
    """
    if not isinstance(data, Trajectories):
        raise ValueError(f"data must be Trajectories, got {type(data).__name__}")
    check_rng(rng)
    if (candidate is None) == (search is None):
        raise ValueError("give exactly one of candidate and search")
    if estimator not in GATE_ESTIMATORS:
        raise ValueError(f"estimator must be one of {GATE_ESTIMATORS}, got {estimator!r}")
    if bound not in GATE_BOUNDS:
        raise ValueError(f"bound must be one of {GATE_BOUNDS}, got {bound!r}")
    d = check_delta(delta)
    if not math.isfinite(float(baseline)):
        raise ValueError(f"baseline must be finite, got {baseline!r}")
    if not (0.0 < selection_fraction < 1.0):
        raise ValueError(f"selection_fraction must be in (0, 1), got {selection_fraction!r}")
    if reward_range is None:
        if bound in ("thomas", "ch"):
            raise ValueError(f"bound {bound!r} needs reward_range=(r_min, r_max), got None")
        r_min, r_max = 0.0, math.inf
    else:
        r_min, r_max = (float(v) for v in reward_range)
        if not (math.isfinite(r_min) and math.isfinite(r_max) and r_max >= r_min):
            raise ValueError(f"reward_range must be finite with r_max >= r_min, got {reward_range}")
        lo, hi = float(data.rewards.min()), float(data.rewards.max())
        if lo < r_min or hi > r_max:
            raise ValueError(
                f"rewards must lie in reward_range [{r_min}, {r_max}], got [{lo}, {hi}]"
            )
    if bound == "ch" and data.behavior_policy is None:
        raise ValueError("bound 'ch' needs data.behavior_policy to bound the importance weights")

    if candidate is not None:
        select_data, safety_data = None, data
    else:
        perm = rng.permutation(data.n)
        n_sel = (
            min(max(1, int(round(selection_fraction * data.n))), data.n - 1) if data.n > 1 else 0
        )
        select_data = data.subset(perm[:n_sel]) if n_sel else None
        safety_data = data.subset(perm[n_sel:])
    n_selection = 0 if select_data is None else select_data.n
    n_safety = safety_data.n

    if candidate is not None:
        policy_raw = np.asarray(candidate)
    elif select_data is None:
        raise ValueError("a search needs at least 2 trajectories (one to select, one to test)")
    else:
        assert search is not None  # exactly one of candidate/search was checked above
        policy_raw = _select(select_data, search, n_safety, d, baseline, estimator, r_min)
    if data.behavior_policy is not None:
        n_s, n_a = data.behavior_policy.shape
    elif policy_raw.ndim == 2:
        n_s, n_a = policy_raw.shape
    else:
        raise ValueError(f"candidate must have shape (S, A), got {policy_raw.shape}")
    policy = check_policy(policy_raw, n_s, n_a, "candidate")

    x, shift = _samples(safety_data, policy, estimator, r_min)
    est = float(x.mean()) + shift
    base = float(baseline)

    def decision(deploy: bool, lb: float, reason: str) -> SafetyDecision:
        return SafetyDecision(
            deploy, policy, lb, est, base, d, n_selection, n_safety, estimator, bound, reason
        )

    if n_safety < _MIN_SAFETY[bound]:
        return decision(
            False,
            -math.inf,
            f"not deployed: {n_safety} safety trajectories, bound {bound!r} needs "
            f"{_MIN_SAFETY[bound]}",
        )
    upper = math.inf
    if bound == "ch" and data.behavior_policy is not None:
        rho = max_importance_ratio(policy, data.behavior_policy)
        disc = safety_data.discounts
        if estimator == "is":
            upper = (r_max - r_min) * rho**safety_data.horizon * float(disc.sum())
        else:
            upper = (r_max - r_min) * float(disc @ rho ** np.arange(1, safety_data.horizon + 1))
        upper *= (
            1.0 + 1e-12
        )  # a sample at the worst case must not fail the range check on round-off
    lb = _bound(x, bound, d, upper, rng) + shift
    if math.isfinite(lb) and lb > base:
        return decision(True, lb, f"deployed: lower bound {lb:.6g} > baseline {base:.6g}")
    return decision(False, lb, f"not deployed: lower bound {lb:.6g} <= baseline {base:.6g}")
