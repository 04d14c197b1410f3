"""Ranking-SVM on behavioral descriptors (Joachims 2005), solved exactly in the dual.

APRIL's preference-based policy return estimate (seed 1, slides "Preference-based Policy Return
Estimate" and "Ranking-SVM"): given descriptors phi(pi) in R^d and ordering constraints
"i preferred over j", find a linear utility ``w`` solving the primal

    minimize    F(w) = 1/2 |w|^2 + C sum_l c_l xi_l + C sum_k c_k zeta_k
    subject to  <w, phi(i_l) - phi(j_l)> >= 1 - xi_l,  xi_l >= 0      (constraint l: i_l > j_l)
                |<w, phi(a_k) - phi(b_k)>| <= zeta_k                   (tie k: a_k ~ b_k)

with per-constraint weights c_l > 0 (1 by default). Ties (``tie_mode="two_sided"``) are two soft
constraints ``<w, t_k> <= zeta+`` and ``-<w, t_k> <= zeta-`` with hinge at 0 (no margin), each
penalized ``C c_k``; at the optimum at most one slack is positive, so the tie costs exactly
``C c_k |<w, t_k>|`` and ``zeta_k = |<w, t_k>|``. ``tie_mode="drop"`` ignores ties.

Dual. Stack the difference vectors as rows G = [z_1..z_m; t_1..t_k] (z_l = phi(i_l) - phi(j_l),
t_k = phi(a_k) - phi(b_k)), Gram matrix Q = G G^T. The dual is the box-constrained QP

    minimize  f(a) = 1/2 a^T Q a - b^T a,   lo <= a <= hi,
    b = (1, .., 1, 0, .., 0),  lo = (0, .., 0, -C c_k),  hi = (C c_l, .., C c_k),

and w = G^T a (a tie's dual variable gamma_k = beta-_k - beta+_k of its two hinge constraints).
The duality gap F(w(a)) + f(a) equals the Frank-Wolfe gap of the box QP,
sum_i (a_i - a*_i) g_i with g = Q a - b and a*_i = hi_i if g_i < 0 else lo_i, a sum of
non-negative terms (one per constraint: its complementary-slackness violation). Stopping test:
gap <= max(tol * F, rounding floor), the floor being the gap that the rounding error of g alone
can produce (about 4 eps sum_i width_i (max_i Q_ii |a|_1 + 1)). For descriptors of order 1 and
moderate C the floor is many orders below 1e-10 F; it binds only for badly scaled problems (e.g.
descriptors of order 1e3 with C of order 1e3, where the margin 1 is lost in the rounding of large
dual terms), where no double-precision dual method can do better.

Solver: a primal active-set method on the dual (Nocedal & Wright, ch. 16.5), exact for this
small problem (m up to a few hundred, d up to ~100). On the free set it takes the Newton step
solving Q_FF p = -g_F (Cholesky when the free rows are independent; otherwise the minimum-norm
step from an eigendecomposition, since Q is singular whenever m > d or rows repeat), or, when
-g_F has a component in the null space of Q_FF, a zero-curvature descent direction along that
null space (it leaves w unchanged and ends on a bound); an exact line search clipped by the box;
a variable blocking the step joins the bound set. At a subspace minimum the bound variables with
the largest gap contributions (up to four) are released, each by an exact coordinate step (as in
dual coordinate descent, Hsieh et al. 2008), which strictly decreases f, so no active set recurs. Warm starts
(``alpha0``, ``warm_start=True``, :func:`solve_with_extra`) start from given dual variables.

APRIL's hot path asks, for many candidates pi, for the solution with ONE constraint added
(pi > pi_t gives w+, pi_t > pi gives w-): :func:`solve_with_extra` reuses the base Gram matrix
(one new row and column per candidate), starts from the base duals with the new dual at 0, and
returns the base solution unchanged, without iterating, for every candidate whose new constraint
already holds with margin >= 1 under the base w.
"""

from __future__ import annotations

import operator
import warnings
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack as _lapack

__all__ = [
    "ConvergenceWarning",
    "ExtraSolutions",
    "RankingSVM",
    "solve_with_extra",
]

TieMode = Literal["two_sided", "drop"]
_TIE_MODES = ("two_sided", "drop")
_EPS = float(np.finfo(np.float64).eps)
_TINY = float(np.finfo(np.float64).tiny)
_MAX_REFINEMENTS = 3
# Cholesky pivots below sqrt(_CHOL_RTOL * max diag) mean a (nearly) singular free set: use eigh.
_CHOL_RTOL = 1e-10
# Safety factor on the estimated rounding error of the gradient.
_NOISE_FACTOR = 4.0
# Bound variables released per subspace minimum (the largest gap contributions first): 4 cut the
# iterations of add-one solves by ~30% against 1 in the timings of the report; releasing all
# violators at once was slower.
_RELEASE_BATCH = 4


class ConvergenceWarning(RuntimeWarning):
    """The dual solver stopped (max_iter, or no further progress) above the gap tolerance."""


# ------------------------------------------------------------------------------ box QP solver


# OpenBLAS runs a product on the calling thread only below a size (interface/gemm.c and gemv.c:
# m n k <= 4 * 65536 for gemm, m n < 4 * 2304 for gemv). Above it, threads are woken per call,
# and on a busy 2-core machine a sporadic (200, 32) x (32, 200) product took 4-27 ms instead of
# 0.05 ms. The problems here are small, so products are split into row blocks that stay under
# those sizes (each output entry is still one dot product), with no thread hand-offs.
_GEMM_SINGLE_THREAD = 4 * 65536
_GEMV_SINGLE_THREAD = 4 * 2304 - 1


def _mm(A: NDArray[np.float64], B: NDArray[np.float64]) -> NDArray[np.float64]:
    """``A @ B`` for 2-d ``A`` and 1-d or 2-d ``B``, in row blocks of ``A`` (see above)."""
    if B.ndim == 1:
        rows = _GEMV_SINGLE_THREAD // max(A.shape[1], 1)
    else:
        rows = _GEMM_SINGLE_THREAD // max(A.shape[1] * B.shape[1], 1)
    rows = max(rows, 1)
    if A.shape[0] <= rows:
        return A @ B
    return np.concatenate([A[i : i + rows] @ B for i in range(0, A.shape[0], rows)])


@dataclass
class _QPState:
    alpha: NDArray[np.float64]
    grad: NDArray[np.float64]
    n_iter: int
    gap: float
    converged: bool


def _gap_and_dual(
    b: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    alpha: NDArray[np.float64],
    grad: NDArray[np.float64],
) -> tuple[float, float]:
    """Duality gap (a sum of non-negative terms) and dual objective -f(alpha), given the gradient.

    gap = sum_i (alpha_i - a*_i) g_i with a*_i = hi_i if g_i < 0 else lo_i (Frank-Wolfe gap).
    """
    gap = float(np.maximum((alpha - np.where(grad < 0.0, hi, lo)) * grad, 0.0).sum())
    dual = 0.5 * float(alpha @ (b - grad))
    return gap, dual


def _direction(
    QFF: NDArray[np.float64], gF: NDArray[np.float64], widthF: NDArray[np.float64], tol_abs: float
) -> tuple[NDArray[np.float64], bool]:
    """Search direction on the free set: (p, True) for the Newton step, (p, False) for a descent
    direction of zero curvature (null space of Q_FF), used when the Newton system is inconsistent.
    """
    nF = gF.shape[0]
    diag_max = float(QFF.diagonal().max())
    if diag_max > 0.0:
        # Cholesky first: linearly independent free rows are the common case, and dpotrf is an
        # order of magnitude cheaper than an eigendecomposition.
        L, info = _lapack.dpotrf(QFF, lower=1, clean=0)
        if info == 0 and float(np.diagonal(L).min()) ** 2 > _CHOL_RTOL * diag_max:
            x, info = _lapack.dpotrs(L, gF, lower=1)
            if info == 0:
                return -x, True
    evals, evecs = _lapack.dsyevd(QFF)[:2]
    lam_max = max(float(evals[-1]), 0.0)
    keep = evals > lam_max * nF * _EPS * 1e3
    coef = _mm(evecs.T, gF)
    g_null = _mm(evecs[:, ~keep], coef[~keep])
    if float(widthF @ np.abs(g_null)) > 0.5 * tol_abs:
        return -g_null, False
    return -_mm(evecs[:, keep], coef[keep] / evals[keep]), True


def _solve_box_qp(
    Q: NDArray[np.float64],
    G: NDArray[np.float64],
    b: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    alpha: NDArray[np.float64],
    grad: NDArray[np.float64] | None,
    *,
    tol: float,
    max_iter: int,
) -> _QPState:
    """Minimize 1/2 a'Qa - b'a on lo <= a <= hi (Q = G G^T PSD, lo < hi) from a feasible alpha.

    ``grad`` = Q alpha - b if known (saves one mat-vec). Returns the final state; the gap is the
    Frank-Wolfe / Ranking-SVM duality gap at the returned alpha. Fresh gradients are computed as
    G (G^T alpha) - b: two (n, d) products instead of one (n, n), and below the size at which
    OpenBLAS starts threads (which stalled single calls for ~8 ms on a busy 2-core machine).
    """

    def fresh_grad() -> NDArray[np.float64]:
        return _mm(G, _mm(G.T, alpha)) - b

    n = b.shape[0]
    alpha = np.clip(alpha, lo, hi)
    if n == 0:
        return _QPState(alpha, np.zeros(0), 0, 0.0, True)
    grad = fresh_grad() if grad is None else grad.copy()
    free = (alpha > lo) & (alpha < hi)
    width = hi - lo
    # Rounding floor of the gap: each g_i = (Q alpha)_i - b_i carries an error of about
    # eps * sum_j |Q_ij alpha_j| <= eps * max_i Q_ii * |alpha|_1 (Q is PSD), and the gap weighs
    # each g_i by at most width_i. Badly scaled problems (large C with large descriptors) cannot
    # get below it; well-scaled ones sit far below tol * F.
    noise_scale = _NOISE_FACTOR * _EPS * float(width.sum())
    q_max = float(Q.diagonal().max())

    def tolerance(gap: float, dual: float) -> float:
        floor = noise_scale * (q_max * float(np.abs(alpha).sum()) + 1.0)
        return max(tol * max(dual + gap, _TINY), floor)

    gap, dual = _gap_and_dual(b, lo, hi, alpha, grad)
    tol_abs = tolerance(gap, dual)
    at_check = not free.any()
    refinements = 0
    n_iter = 0
    while True:
        if at_check:
            gap, dual = _gap_and_dual(b, lo, hi, alpha, grad)
            tol_abs = tolerance(gap, dual)
            if gap <= tol_abs:
                # Confirm with a fresh gradient (the running one accumulates rounding).
                grad = fresh_grad()
                gap, dual = _gap_and_dual(b, lo, hi, alpha, grad)
                tol_abs = tolerance(gap, dual)
                if gap <= tol_abs:
                    return _QPState(alpha, grad, n_iter, gap, True)
            # Gap contribution of each bound variable whose gradient points into the box.
            contrib = np.where(alpha <= lo, -grad, grad) * width
            contrib[free] = 0.0
            threshold = 0.5 * tol_abs / n
            order = np.argsort(-contrib)[:_RELEASE_BATCH]
            if contrib[order[0]] > threshold:
                refinements = 0
                for j in order:
                    if free[j]:
                        continue
                    # Re-check with the gradient updated by the previous coordinate steps.
                    g_j = grad[j]
                    if alpha[j] <= lo[j]:
                        if -g_j * width[j] <= threshold:
                            continue
                    elif g_j * width[j] <= threshold:
                        continue
                    qjj = Q[j, j]
                    if qjj > 0.0:
                        new = min(max(alpha[j] - g_j / qjj, lo[j]), hi[j])
                    else:  # a zero difference vector: the constraint can never hold
                        new = hi[j] if g_j < 0.0 else lo[j]
                    grad += (new - alpha[j]) * Q[j]
                    alpha[j] = new
                    free[j] = lo[j] < new < hi[j]
            else:
                # The gap sits on free variables: polish with further Newton steps.
                refinements += 1
                if refinements > _MAX_REFINEMENTS:
                    return _QPState(alpha, grad, n_iter, gap, False)
                grad = fresh_grad()
        if n_iter >= max_iter:
            grad = fresh_grad()
            gap, _ = _gap_and_dual(b, lo, hi, alpha, grad)
            return _QPState(alpha, grad, n_iter, gap, gap <= tol_abs)
        n_iter += 1
        at_check = True
        F = np.flatnonzero(free)
        if F.size == 0:
            continue
        gF = grad[F]
        QF = Q[F]  # (|F|, n) rows; Q is symmetric, so these are also the columns
        QFF = QF[:, F]
        p, newton = _direction(QFF, gF, width[F], tol_abs)
        slope = float(gF @ p)
        if not slope < 0.0:
            continue  # already the subspace minimum
        if newton:
            tau_opt = 1.0
        else:
            curv = float(p @ _mm(QFF, p))
            tau_opt = -slope / curv if curv > 0.0 else np.inf
        aF = alpha[F]
        loF = lo[F]
        hiF = hi[F]
        room = np.where(p > 0.0, hiF - aF, loF - aF)
        ratios = np.divide(room, p, out=np.full(F.size, np.inf), where=p != 0.0)
        k = int(np.argmin(ratios))
        tau_b = max(float(ratios[k]), 0.0)
        blocked = tau_b < tau_opt
        tau = tau_b if blocked else tau_opt
        step = tau * p
        alpha[F] = np.minimum(np.maximum(aF + step, loF), hiF)
        grad += _mm(QF.T, step)
        if blocked:
            jb = F[k]
            alpha[jb] = hiF[k] if p[k] > 0.0 else loF[k]
            free[jb] = False
            at_check = False
        elif not newton:
            at_check = False


# ------------------------------------------------------------------------------ validation


def _check_params(C: Any, tie_mode: Any, tol: Any, max_iter: Any) -> None:
    if isinstance(C, bool) or not isinstance(C, int | float | np.floating | np.integer):
        raise ValueError(f"C must be a positive finite number, got {C!r}")
    if not (np.isfinite(C) and C > 0):
        raise ValueError(f"C must be a positive finite number, got {C!r}")
    if tie_mode not in _TIE_MODES:
        raise ValueError(f"tie_mode must be one of {_TIE_MODES}, got {tie_mode!r}")
    if isinstance(tol, bool) or not isinstance(tol, int | float | np.floating):
        raise ValueError(f"tol must be a positive number below 1, got {tol!r}")
    if not (0.0 < tol < 1.0):
        raise ValueError(f"tol must be a positive number below 1, got {tol!r}")
    try:
        mi = operator.index(max_iter)
    except TypeError:
        raise ValueError(f"max_iter must be a positive integer, got {max_iter!r}") from None
    if isinstance(max_iter, bool) or mi < 1:
        raise ValueError(f"max_iter must be a positive integer, got {max_iter!r}")


def _as_matrix(x: ArrayLike, name: str, d: int | None = None) -> NDArray[np.float64]:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real array of shape (n, d), got {x!r}") from exc
    if a.ndim != 2 or (d is not None and a.shape[1] != d):
        want = "(n, d)" if d is None else f"(n, {d})"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got non-finite entries")
    return a


def _as_pairs(x: ArrayLike | None, n: int, name: str) -> NDArray[np.int64]:
    if x is None:
        return np.zeros((0, 2), dtype=np.int64)
    a = np.asarray(x)
    if a.size == 0:
        a = a.reshape(0, 2)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{name} must have shape (m, 2), got {a.shape}")
    if a.shape[0] and (a.dtype == bool or not np.issubdtype(a.dtype, np.integer)):
        raise ValueError(f"{name} must hold integer indices, got dtype {a.dtype}")
    a = a.astype(np.int64)
    if a.size and (a.min() < 0 or a.max() >= n):
        bad = a[(a < 0) | (a >= n)][0]
        raise ValueError(f"{name} indices must be in [0, {n}), got {bad}")
    same = np.flatnonzero(a[:, 0] == a[:, 1])
    if same.size:
        raise ValueError(
            f"{name} must pair two different policies, got row {same[0]} = {a[same[0]].tolist()}"
        )
    return a


def _as_weights(x: ArrayLike | None, m: int, name: str) -> NDArray[np.float64]:
    if x is None:
        return np.ones(m)
    try:
        w = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real array of shape ({m},), got {x!r}") from exc
    if w.shape != (m,):
        raise ValueError(f"{name} must have shape {(m,)}, got {w.shape}")
    if not np.all(np.isfinite(w) & (w > 0)):
        raise ValueError(f"{name} must be positive and finite, got {w}")
    return w


def _as_alpha(
    x: ArrayLike | None, lo: NDArray[np.float64], hi: NDArray[np.float64], name: str
) -> NDArray[np.float64] | None:
    if x is None:
        return None
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real array of shape {lo.shape}, got {x!r}") from exc
    if a.shape != lo.shape:
        raise ValueError(f"{name} must have shape {lo.shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a}")
    return np.clip(a, lo, hi)


# ------------------------------------------------------------------------------ the model


@dataclass(frozen=True)
class _Problem:
    """The fitted dual problem, kept for add-one-constraint solves."""

    G: NDArray[np.float64]  # (M, d) difference vectors, constraints then ties
    Q: NDArray[np.float64]  # (M, M) Gram matrix G G^T
    b: NDArray[np.float64]  # (M,)
    lo: NDArray[np.float64]  # (M,)
    hi: NDArray[np.float64]  # (M,)
    alpha: NDArray[np.float64]  # (M,) solution
    grad: NDArray[np.float64]  # (M,) Q alpha - b at the solution
    c: NDArray[np.float64]  # (m,) constraint weights
    ct: NDArray[np.float64]  # (k,) tie weights
    n_constraints: int  # m; rows m.. are ties


class RankingSVM:
    """Linear Ranking-SVM w on descriptors, from pairwise preferences and ties.

    Args:
        C: slack penalty, > 0.
        tie_mode: ``"two_sided"`` (tie k costs ``C c_k |<w, phi(a_k) - phi(b_k)>|``) or ``"drop"``.
        tol: relative duality-gap tolerance: stop when F(w) - D(alpha) <= tol * F(w) (or at the
            rounding floor, see the module docstring).
        max_iter: cap on active-set iterations.
        warm_start: if True, ``fit`` starts from the previous ``alpha_`` / ``tie_alpha_`` (their
            first entries, new constraints starting at 0), which suits an archive that grows by
            appending constraints.

    Attributes:
        w_: (d,) learned utility weights.
        alpha_: (m,) dual variables of the constraints, in [0, C c_l].
        tie_alpha_: (k,) dual variables of the ties, in [-C c_k, C c_k] (empty when dropped).
        slacks_: (m,) xi_l = max(0, 1 - <w, z_l>).
        tie_slacks_: (k,) zeta_k = |<w, t_k>|.
        objective_: F(w) = 1/2 |w|^2 + C sum c_l xi_l + C sum c_k zeta_k.
        duality_gap_: F(w) - D(alpha) at the solution (>= 0).
        n_iter_: active-set iterations used.
        n_features_in_: d.
    """

    # Learned state, set by ``fit`` (declared here so the types are known before the first fit).
    w_: NDArray[np.float64]
    alpha_: NDArray[np.float64]
    tie_alpha_: NDArray[np.float64]
    slacks_: NDArray[np.float64]
    tie_slacks_: NDArray[np.float64]
    objective_: float
    duality_gap_: float
    n_iter_: int
    n_features_in_: int
    _problem_: _Problem

    def __init__(
        self,
        C: float = 1.0,
        tie_mode: TieMode = "two_sided",
        tol: float = 1e-10,
        max_iter: int = 10_000,
        warm_start: bool = False,
    ) -> None:
        self.C = C
        self.tie_mode = tie_mode
        self.tol = tol
        self.max_iter = max_iter
        self.warm_start = warm_start

    def fit(
        self,
        descriptors: ArrayLike,
        constraints: ArrayLike,
        weights: ArrayLike | None = None,
        ties: ArrayLike | None = None,
        tie_weights: ArrayLike | None = None,
        alpha0: ArrayLike | None = None,
        tie_alpha0: ArrayLike | None = None,
    ) -> RankingSVM:
        """Solve the Ranking-SVM.

        Args:
            descriptors: (n, d) descriptors phi of the archived policies.
            constraints: (m, 2) integer rows (winner, loser); m may be 0.
            weights: (m,) positive constraint weights c_l (default 1).
            ties: (k, 2) integer rows of tied policies, or None.
            tie_weights: (k,) positive tie weights (default 1).
            alpha0: (m,) warm-start duals (clipped to [0, C c_l]); overrides ``warm_start``.
            tie_alpha0: (k,) warm-start tie duals (clipped to [-C c_k, C c_k]).

        Returns:
            self.
        """
        _check_params(self.C, self.tie_mode, self.tol, self.max_iter)
        X = _as_matrix(descriptors, "descriptors")
        n, d = X.shape
        pairs = _as_pairs(constraints, n, "constraints")
        m = pairs.shape[0]
        c = _as_weights(weights, m, "weights")
        tie_pairs = _as_pairs(ties, n, "ties")
        ct = _as_weights(tie_weights, tie_pairs.shape[0], "tie_weights")
        if self.tie_mode == "drop":
            tie_pairs, ct = tie_pairs[:0], ct[:0]
        k = tie_pairs.shape[0]
        C = float(self.C)
        G = np.concatenate(
            [X[pairs[:, 0]] - X[pairs[:, 1]], X[tie_pairs[:, 0]] - X[tie_pairs[:, 1]]]
        )
        b = np.concatenate([np.ones(m), np.zeros(k)])
        lo = np.concatenate([np.zeros(m), -C * ct])
        hi = np.concatenate([C * c, C * ct])
        a_c = _as_alpha(alpha0, lo[:m], hi[:m], "alpha0")
        a_t = _as_alpha(tie_alpha0, lo[m:], hi[m:], "tie_alpha0")
        if self.warm_start and hasattr(self, "alpha_"):
            if a_c is None:
                a_c = np.zeros(m)
                keep = min(m, self.alpha_.shape[0])
                a_c[:keep] = np.clip(self.alpha_[:keep], lo[:keep], hi[:keep])
            if a_t is None:
                a_t = np.zeros(k)
                keep = min(k, self.tie_alpha_.shape[0])
                a_t[:keep] = np.clip(self.tie_alpha_[:keep], lo[m : m + keep], hi[m : m + keep])
        alpha = np.concatenate(
            [np.zeros(m) if a_c is None else a_c, np.zeros(k) if a_t is None else a_t]
        )
        # gemm, not A @ A.T (numpy sends that to syrk, not covered by the row blocking).
        Q = _mm(G, np.ascontiguousarray(G.T))
        state = _solve_box_qp(
            Q, G, b, lo, hi, alpha, None, tol=float(self.tol), max_iter=self.max_iter
        )
        w = _mm(G.T, state.alpha) if G.shape[0] else np.zeros(d)
        if not state.converged:
            warnings.warn(
                f"RankingSVM stopped after {state.n_iter} iterations with duality gap "
                f"{state.gap:.3e} above tol * F = {self.tol:g} * F",
                ConvergenceWarning,
                stacklevel=2,
            )
        margins = _mm(G, w)
        self.w_ = w
        self.alpha_ = state.alpha[:m].copy()
        self.tie_alpha_ = state.alpha[m:].copy()
        self.slacks_ = np.maximum(1.0 - margins[:m], 0.0)
        self.tie_slacks_ = np.abs(margins[m:])
        self.objective_ = _objective(w, self.slacks_, c, self.tie_slacks_, ct, C)
        self.duality_gap_ = state.gap
        self.n_iter_ = state.n_iter
        self.n_features_in_ = d
        self._problem_ = _Problem(G, Q, b, lo, hi, state.alpha, state.grad, c, ct, m)
        return self

    def score(self, phi: ArrayLike) -> NDArray[np.float64]:
        """Estimated utility <w, phi> of each row of ``phi`` (k, d); returns (k,)."""
        self._check_fitted()
        P = _as_matrix(phi, "phi", self.n_features_in_)
        return _mm(P, self.w_)

    def _check_fitted(self) -> None:
        if not hasattr(self, "w_"):
            raise ValueError("this RankingSVM is not fitted yet: call fit() first")


def _objective(
    w: NDArray[np.float64],
    slacks: NDArray[np.float64],
    c: NDArray[np.float64],
    tie_slacks: NDArray[np.float64],
    ct: NDArray[np.float64],
    C: float,
) -> float:
    return 0.5 * float(w @ w) + C * float(c @ slacks) + C * float(ct @ tie_slacks)


# ------------------------------------------------------------------------------ add one


@dataclass(frozen=True)
class ExtraSolutions:
    """Solutions of the base problem with one extra constraint each.

    Attributes:
        w: (k, d) utility weights, row i for the problem with extra constraint i.
        objective: (k,) F(w) of each problem (including the extra constraint's slack).
        alpha_extra: (k,) dual variable of each extra constraint (0 when it already held).
        n_iter: (k,) active-set iterations (0 when the base solution was already optimal).
    """

    w: NDArray[np.float64]
    objective: NDArray[np.float64]
    alpha_extra: NDArray[np.float64]
    n_iter: NDArray[np.int64]


def solve_with_extra(
    model: RankingSVM, extra_diffs: ArrayLike, weight: float = 1.0
) -> ExtraSolutions:
    """Solve, for each row z_i of ``extra_diffs``, the fitted problem plus ``<w, z_i> >= 1 - xi``.

    Row i is ``phi(winner) - phi(loser)`` of the one constraint added to problem i. Each solve
    warm-starts from the base duals with the new dual at 0 and reuses the base Gram matrix, so
    only the new row/column ``G z_i`` is computed (all at once, one matrix product). A candidate
    whose constraint already holds (``<w_base, z_i> >= 1``) gets the base solution unchanged.

    Args:
        model: a fitted :class:`RankingSVM` (its C, tol, max_iter are used).
        extra_diffs: (k, d) difference vectors.
        weight: weight c > 0 of each added constraint.

    Returns:
        An :class:`ExtraSolutions` with one row per extra constraint.
    """
    model._check_fitted()
    prob: _Problem = model._problem_
    d = model.n_features_in_
    Z = _as_matrix(extra_diffs, "extra_diffs", d)
    if isinstance(weight, bool) or not isinstance(weight, int | float | np.floating | np.integer):
        raise ValueError(f"weight must be a positive finite number, got {weight!r}")
    if not (np.isfinite(weight) and weight > 0):
        raise ValueError(f"weight must be a positive finite number, got {weight!r}")
    c_new = float(weight)
    C = float(model.C)
    k = Z.shape[0]
    M = prob.b.shape[0]
    m = prob.n_constraints
    w_base = model.w_
    margins = _mm(Z, w_base)
    W = np.tile(w_base, (k, 1))
    objective = np.full(k, model.objective_)
    alpha_extra = np.zeros(k)
    n_iter = np.zeros(k, dtype=np.int64)
    todo = np.flatnonzero(margins < 1.0)
    if todo.size == 0:
        return ExtraSolutions(W, objective, alpha_extra, n_iter)
    cross = _mm(
        prob.G, np.ascontiguousarray(Z[todo].T)
    )  # (M, |todo|): the new Gram column of each problem
    sq = np.einsum("ij,ij->i", Z[todo], Z[todo])
    Qx = np.empty((M + 1, M + 1))
    Qx[:M, :M] = prob.Q
    Gx = np.empty((M + 1, d))
    Gx[:M] = prob.G
    b = np.append(prob.b, 1.0)
    lo = np.append(prob.lo, 0.0)
    hi = np.append(prob.hi, C * c_new)
    alpha0 = np.append(prob.alpha, 0.0)
    for col, i in enumerate(todo):
        Qx[:M, M] = cross[:, col]
        Qx[M, :M] = cross[:, col]
        Qx[M, M] = sq[col]
        Gx[M] = Z[i]
        grad0 = np.append(prob.grad, margins[i] - 1.0)
        state = _solve_box_qp(
            Qx, Gx, b, lo, hi, alpha0, grad0, tol=float(model.tol), max_iter=model.max_iter
        )
        if not state.converged:
            warnings.warn(
                f"solve_with_extra: candidate {i} stopped after {state.n_iter} iterations with "
                f"duality gap {state.gap:.3e}",
                ConvergenceWarning,
                stacklevel=2,
            )
        a = state.alpha
        w = _mm(Gx.T, a)
        g_margins = _mm(Gx, w)
        slacks = np.maximum(1.0 - g_margins[:m], 0.0)
        tie_slacks = np.abs(g_margins[m:M])
        xi_new = max(1.0 - float(g_margins[M]), 0.0)
        W[i] = w
        objective[i] = _objective(w, slacks, prob.c, tie_slacks, prob.ct, C) + C * c_new * xi_new
        alpha_extra[i] = a[M]
        n_iter[i] = state.n_iter
    return ExtraSolutions(W, objective, alpha_extra, n_iter)
