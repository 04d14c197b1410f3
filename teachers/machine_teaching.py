"""Machine teaching for inverse RL: Set Cover Optimal Teaching (SCOT), and a random baseline.

Seed 2 (Niekum), "Bad assumption #4: demonstration data should be treated as i.i.d.", after Brown &
Niekum, "Machine teaching for inverse reinforcement learning: algorithms and applications", AAAI
2019. A teacher who knows the reward ``R(s) = w* . phi(s)`` picks the fewest demonstrations that
pin the learner's ``w`` down to the *behavioral equivalence class* of the optimal policy:

    BEC(pi) = {w in R^k | pi is optimal under R(s) = w^T phi(s)}

Theorem 1 (Ng & Russell 2000), for the deterministic ``pi`` the teacher demonstrates: ``BEC(pi)``
is the intersection of the half-spaces ``w^T (mu_pi^(s, pi(s)) - mu_pi^(s, b)) >= 0`` for all
``s`` and ``b``, where ``mu_pi^(s, a)`` are the feature expectations of taking ``a`` in ``s`` and
following ``pi`` after (:meth:`scenarios.mdps.feature_grid.FeatureGrid.
state_action_feature_expectations`), i.e. ``Q^pi(s, pi(s)) >= Q^pi(s, b)``. (The seed writes the
condition for every ``a`` in ``argmax Q*``; that is the class of the set of all optimal policies.
The teacher shows one deterministic ``pi``, and each of its ``(s, pi(s))`` pairs yields exactly the
rows above.) Corollary 1: a demonstration ``D`` gives ``BEC(D | pi)``, the half-spaces of the
``(s, a) in D``.

SCOT (:func:`scot`; the cover problem and its greedy order alone: :func:`scot_cover`):

1. the half-space normals of ``BEC(pi)``, scaled to unit length; rows that vanish (``b`` as good
   as ``pi(s)`` for every ``w``) and duplicates are dropped; ``pi`` is an optimal policy under the
   grid's weights, or a given deterministic policy (``policy=``: the teacher of a reward under
   which that policy is optimal);
2. redundant half-spaces are removed (:func:`remove_redundant_constraints`). By Farkas' lemma
   ``c_i . w >= 0`` is implied by ``C w >= 0`` exactly when ``c_i`` is a non-negative combination
   of the rows of ``C``; row ``i`` goes when the non-negative least-squares residual of ``c_i`` on
   the other remaining rows (``scipy.optimize.nnls``) is ``<= tol``, so removing it leaves the cone
   unchanged;
3. candidate demonstrations: one trajectory of ``pi`` of ``horizon`` steps from each start state
   (default: every state), each with its set of ``BEC(D | pi)`` rows;
4. greedy set cover: repeatedly take the candidate covering the most still-uncovered
   non-redundant rows (a row is covered by an identical unit normal, to ``tol``; first candidate
   on ties), until all are covered, or for the first ``max_demos`` picks. Greedy set cover is
   within a factor ``1 + ln n`` of the smallest cover. A candidate covers exactly the rows its
   visited states cover, so the cover is computed once per state and the candidates' covers are
   ORs of those.

The random baseline (:func:`random_teaching`) adds candidates in a random order until the union of
their half-spaces imply every BEC half-space (checked by a linear program, :func:`implied`). That
stopping test is weaker than SCOT's exact cover (an exact cover implies the BEC, not conversely),
so the comparison favours the baseline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog, nnls

from scenarios.mdps.feature_grid import FeatureGrid

__all__ = [
    "ScotCover",
    "TeachingResult",
    "bec_constraints",
    "candidate_demos",
    "demo_constraints",
    "implied",
    "random_teaching",
    "remove_redundant_constraints",
    "scot",
    "scot_cover",
    "unique_rows",
]

_ZERO = 1e-10  # a constraint normal shorter than this is the trivial 0 >= 0

Trajectory = tuple[np.ndarray, np.ndarray]


def _check_constraints(c: np.ndarray, name: str = "constraints") -> np.ndarray:
    arr = np.asarray(c, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 1:
        raise ValueError(f"{name} must have shape (n, k) with k >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _check_tol(tol: object) -> float:
    if (
        isinstance(tol, int | float | np.integer | np.floating)
        and not isinstance(tol, bool)
        and math.isfinite(tol)
        and tol > 0
    ):
        return float(tol)
    raise ValueError(f"tol must be a finite number > 0, got {tol!r}")


def _check_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def _check_policy(grid: FeatureGrid, policy: np.ndarray | None) -> np.ndarray:
    """``policy`` as ``(S,)`` int64 actions; None means an optimal policy under ``grid.weights``."""
    if policy is None:
        return grid.policy_iteration()[2]
    pi = np.asarray(policy)
    if pi.shape != (grid.n_states,) or not np.issubdtype(pi.dtype, np.integer):
        raise ValueError(f"policy must be ({grid.n_states},) int actions, got {pi.shape}")
    if pi.min() < 0 or pi.max() >= grid.n_actions:
        raise ValueError(
            f"policy actions must be in [0, {grid.n_actions}), got [{pi.min()}, {pi.max()}]"
        )
    return pi.astype(np.int64)


def _pair_rows(mu: np.ndarray, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(n, A, k)`` unit normals ``mu(s, a) - mu(s, b)`` of each pair and action ``b`` (zero where
    trivial) and ``(n, A)`` bool: which are not trivial."""
    n, n_a, k = pairs.shape[0], mu.shape[1], mu.shape[2]
    diffs = (mu[pairs[:, 0], pairs[:, 1]][:, None, :] - mu[pairs[:, 0]]).reshape(-1, k)
    norms = np.linalg.norm(diffs, axis=1)
    valid = norms > _ZERO
    unit = np.zeros_like(diffs)
    unit[valid] = diffs[valid] / norms[valid, None]
    return unit.reshape(n, n_a, k), valid.reshape(n, n_a)


def unique_rows(rows: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """The rows of ``rows (n, k)`` with near-duplicates removed, first occurrence kept.

    Rows are taken in order; a row goes when its max abs difference to a row already kept is
    ``<= tol``. (Memory ``O(n^2)``.)
    """
    arr = _check_constraints(rows, "rows")
    n = arr.shape[0]
    close = np.ones((n, n), dtype=bool)
    for f in range(arr.shape[1]):
        close &= np.abs(arr[:, None, f] - arr[None, :, f]) <= tol
    earlier = np.tril(close, k=-1)  # [i, j]: j < i and row j is within tol of row i
    keep = ~np.asarray(earlier.any(axis=1))  # asarray: (n,) bool, for the type checker
    # a row with no close earlier row is kept; the others go when one of their close earlier rows
    # is kept, which the one-pass answer decides unless closeness chains (a ~ b ~ c, not a ~ c)
    if not (earlier[~keep] & keep).any(axis=1).all():
        for i in np.flatnonzero(~keep):
            keep[i] = not (earlier[i] & keep).any()
    return arr[keep]


def demo_constraints(mu_sa: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Unit normals of ``BEC(D | pi)``: ``mu^(s, a) - mu^(s, b)`` for each ``(s, a)`` and ``b``.

    Args:
        mu_sa: ``(S, A, k)`` state-action feature expectations of the demonstrated policy.
        pairs: ``(n, 2)`` int ``(state, action)``.

    Returns:
        ``(m, k)`` unit rows, pair-major then ``b``, trivial ones dropped (duplicates kept).
    """
    mu = np.asarray(mu_sa, dtype=np.float64)
    if mu.ndim != 3:
        raise ValueError(f"mu_sa must have shape (S, A, k), got {mu.shape}")
    p = np.asarray(pairs)
    if p.ndim != 2 or p.shape[1] != 2 or not np.issubdtype(p.dtype, np.integer):
        raise ValueError(f"pairs must be an (n, 2) int array of (state, action), got {p.shape}")
    if p.size and (
        p[:, 0].min() < 0
        or p[:, 0].max() >= mu.shape[0]
        or p[:, 1].min() < 0
        or p[:, 1].max() >= mu.shape[1]
    ):
        raise ValueError(
            f"pairs must have states in [0, {mu.shape[0]}) and actions in [0, {mu.shape[1]})"
        )
    unit, valid = _pair_rows(mu, p)
    return unit[valid]


def bec_constraints(grid: FeatureGrid, policy: np.ndarray | None = None) -> np.ndarray:
    """Unit normals of ``BEC(pi)`` (Theorem 1 for deterministic ``pi``), duplicates removed.

    Args:
        grid: the world.
        policy: ``(S,)`` int; None means an optimal policy under ``grid.weights``.

    Returns:
        ``(m, k)``; ``w`` is in ``BEC(pi)`` iff ``rows @ w >= 0``.
    """
    pi = _check_policy(grid, policy)
    mu = grid.state_action_feature_expectations(pi)
    pairs = np.stack([np.arange(grid.n_states), pi], axis=1)
    return unique_rows(demo_constraints(mu, pairs))


def _min_over_cone(objective: np.ndarray, constraints: np.ndarray) -> float:
    """``min objective . w`` s.t. ``constraints @ w >= 0``, ``|w|_inf <= 1``."""
    k = objective.size
    if constraints.shape[0] == 0:
        return float(-np.abs(objective).sum())
    res = linprog(
        objective,
        A_ub=-constraints,
        b_ub=np.zeros(constraints.shape[0]),
        bounds=[(-1.0, 1.0)] * k,
        method="highs",
    )
    if res.status != 0:
        raise ValueError(f"the LP failed: {res.message}")
    return float(res.fun)


def remove_redundant_constraints(constraints: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Drop half-spaces ``c_i . w >= 0`` implied by the others (module docstring, step 2).

    Rows are tested in order against the rows still kept; of two identical rows the first is
    dropped and the second kept. Row ``i`` is redundant when the non-negative least-squares
    residual ``min_{x >= 0} |C_kept^T x - c_i|`` on the other kept rows is ``<= tol`` (with no
    other row: when ``|c_i| <= tol``). One NNLS per row.

    Args:
        constraints: ``(n, k)`` normals (unit rows, so that ``tol`` is an angle-like distance).
        tol: residual tolerance, > 0.

    Returns:
        ``(m, k)`` the non-redundant rows, in their original order.
    """
    c = _check_constraints(constraints)
    tol = _check_tol(tol)
    keep = np.ones(c.shape[0], dtype=bool)
    idx = np.arange(c.shape[0])
    for i in range(c.shape[0]):
        others = c[keep & (idx != i)]
        if others.shape[0] == 0:
            redundant = bool(np.linalg.norm(c[i]) <= tol)
        else:
            redundant = nnls(others.T, c[i])[1] <= tol
        if redundant:
            keep[i] = False
    return c[keep]


def implied(constraints: np.ndarray, targets: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """``(n_targets,)`` bool: is ``t . w >= 0`` implied by ``constraints @ w >= 0``?

    (``min t . w`` over the cone cut to ``|w|_inf <= 1`` is ``>= -tol``: a linear program per
    target, ``scipy.optimize.linprog`` with HiGHS.)
    """
    c = _check_constraints(constraints)
    t = _check_constraints(targets, "targets")
    if t.shape[1] != c.shape[1]:
        raise ValueError(f"targets must have {c.shape[1]} columns, got {t.shape[1]}")
    return np.array([_min_over_cone(row, c) >= -tol for row in t], dtype=bool)


def candidate_demos(
    grid: FeatureGrid,
    policy: np.ndarray,
    horizon: int,
    starts: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
) -> list[Trajectory]:
    """One trajectory ``(states (H,), actions (H,))`` of ``policy`` from each start state.

    With deterministic moves and a deterministic policy the rollouts are one array recursion
    ``s_{t+1} = next(s_t, pi(s_t))`` (the same trajectories as :meth:`FeatureGrid.rollout`).

    Args:
        grid: the world.
        policy: ``(S,)`` int.
        horizon: steps per trajectory.
        starts: start states; None means every state.
        rng: needed when ``grid.p_success < 1``.
    """
    st = np.arange(grid.n_states) if starts is None else np.asarray(starts)
    pol = np.asarray(policy)
    if grid.p_success != 1.0 or pol.shape != (grid.n_states,):
        return [grid.rollout(policy, int(s), horizon, rng) for s in st]
    pi = _check_policy(grid, pol)
    h = _check_int("horizon", horizon, 1)
    if st.ndim != 1 or not (
        st.size == 0
        or (np.issubdtype(st.dtype, np.integer) and st.min() >= 0 and st.max() < grid.n_states)
    ):
        raise ValueError(
            f"starts must be a 1-d int array of states in [0, {grid.n_states}), got {starts!r}"
        )
    states = np.empty((st.size, h), dtype=np.int64)
    states[:, 0] = st
    for t in range(1, h):
        prev = states[:, t - 1]
        states[:, t] = grid.next_state[prev, pi[prev]]
    actions = pi[states]
    return [(states[i], actions[i]) for i in range(st.size)]


@dataclass(frozen=True)
class ScotCover:
    """SCOT's set cover problem under one policy, and its greedy order (module docstring).

    Attributes:
        policy: ``(S,)`` the deterministic policy taught.
        mu: ``(S, A, k)`` its state-action feature expectations.
        bec: ``(m, k)`` the non-redundant ``BEC(policy)`` half-space normals.
        candidates: the candidate ``(states (H,), actions (H,))`` trajectories of ``policy``.
        covers: ``(n_candidates, m)`` bool, which BEC rows each candidate shows (to ``tol``).
        order: the greedy picks, indices into ``candidates``; it stops when every row is covered
            or no candidate covers a new one.
    """

    policy: np.ndarray
    mu: np.ndarray
    bec: np.ndarray
    candidates: list[Trajectory]
    covers: np.ndarray
    order: list[int]

    @property
    def covered(self) -> np.ndarray:
        """``(m,)`` bool: the BEC rows the picks in ``order`` show."""
        return np.asarray(self.covers[self.order].any(axis=0))  # (m,): an array, not a scalar

    @property
    def complete(self) -> bool:
        """Whether the picks cover every non-redundant BEC row."""
        return bool(self.covered.all())


def scot_cover(
    grid: FeatureGrid,
    horizon: int,
    starts: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
    tol: float = 1e-7,
    *,
    policy: np.ndarray | None = None,
) -> ScotCover:
    """SCOT's steps 1-4 (module docstring) with the whole greedy order; never raises on an
    incomplete cover (see :attr:`ScotCover.complete`).

    Args:
        grid: the world.
        horizon: steps per candidate trajectory.
        starts: candidate start states; None means every state.
        rng: needed when ``grid.p_success < 1`` (noisy candidate rollouts).
        tol: matching and redundancy tolerance, > 0.
        policy: ``(S,)`` int, the deterministic policy to teach; None means an optimal policy
            under ``grid.weights``.
    """
    tol = _check_tol(tol)
    pi = _check_policy(grid, policy)
    mu = grid.state_action_feature_expectations(pi)
    unit, valid = _pair_rows(mu, np.stack([np.arange(grid.n_states), pi], axis=1))  # (S, A, .)
    bec = remove_redundant_constraints(unique_rows(unit[valid]), tol)
    m = bec.shape[0]
    close = np.abs(unit[:, :, None, :] - bec[None, None, :, :]).max(axis=3) <= tol
    state_covers = (close & valid[..., None]).any(axis=1)  # (S, m)
    cands = candidate_demos(grid, pi, horizon, starts, rng)
    if cands:
        covers = state_covers[np.stack([s for s, _ in cands])].any(axis=1)
    else:
        covers = np.zeros((0, m), dtype=bool)
    uncovered = np.ones(m, dtype=bool)
    order: list[int] = []
    while uncovered.any() and covers.shape[0]:
        gains = (covers & uncovered).sum(axis=1)
        best = int(np.argmax(gains))
        if gains[best] == 0:
            break
        order.append(best)
        uncovered &= ~covers[best]
    return ScotCover(pi, mu, bec, cands, covers, order)


@dataclass(frozen=True)
class TeachingResult:
    """The demonstrations a teacher chose.

    Attributes:
        chosen: indices into the candidates, in the order picked.
        demos: the chosen ``(states (H,), actions (H,))`` trajectories.
        bec: ``(m, k)`` the non-redundant BEC half-space normals of the taught policy.
        constraints: ``(n, k)`` the union of the chosen demonstrations' half-space normals.
    """

    chosen: list[int]
    demos: list[Trajectory]
    bec: np.ndarray
    constraints: np.ndarray

    @property
    def n_demos(self) -> int:
        """Number of demonstrations."""
        return len(self.chosen)


def _demo_rows(cover: ScotCover, i: int, tol: float) -> np.ndarray:
    states, actions = cover.candidates[i]
    return unique_rows(demo_constraints(cover.mu, np.stack([states, actions], axis=1)), tol)


def _result(cover: ScotCover, chosen: list[int], rows: list[np.ndarray]) -> TeachingResult:
    k = cover.mu.shape[2]
    union = np.concatenate(rows) if rows else np.zeros((0, k))
    return TeachingResult(chosen, [cover.candidates[i] for i in chosen], cover.bec, union)


def scot(
    grid: FeatureGrid,
    horizon: int,
    starts: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
    tol: float = 1e-7,
    *,
    policy: np.ndarray | None = None,
    max_demos: int | None = None,
) -> TeachingResult:
    """Set Cover Optimal Teaching (module docstring).

    Args:
        grid: the world, with the true weights.
        horizon: steps per candidate trajectory.
        starts: candidate start states; None means every state.
        rng: needed when ``grid.p_success < 1`` (noisy candidate rollouts).
        tol: matching and redundancy tolerance, > 0.
        policy: ``(S,)`` int, the deterministic policy to teach (e.g. an optimal policy of another
            reward); None means an optimal policy under ``grid.weights``.
        max_demos: stop after this many picks (>= 1; fewer when the cover is complete sooner);
            None means until everything is covered.

    Raises:
        ValueError: when the candidates cannot cover the BEC (e.g. too few start states).
    """
    n_max = None if max_demos is None else _check_int("max_demos", max_demos, 1)
    cover = scot_cover(grid, horizon, starts, rng, tol, policy=policy)
    if not cover.complete:
        raise ValueError(
            f"the candidates cover only {int(cover.covered.sum())} of the {cover.bec.shape[0]} "
            "non-redundant BEC half-spaces; expected a full cover (give more start states "
            "or a longer horizon)"
        )
    chosen = cover.order if n_max is None else cover.order[:n_max]
    tol = float(tol)
    return _result(cover, list(chosen), [_demo_rows(cover, i, tol) for i in chosen])


def random_teaching(
    grid: FeatureGrid,
    horizon: int,
    rng: np.random.Generator,
    starts: np.ndarray | None = None,
    tol: float = 1e-7,
) -> TeachingResult:
    """Candidates in a random order until their half-spaces imply the BEC (module docstring).

    Raises:
        ValueError: when all candidates together do not imply the BEC.
    """
    cover = scot_cover(grid, horizon, starts, rng, tol)
    bec, k = cover.bec, grid.n_features
    order = rng.permutation(len(cover.candidates))
    chosen: list[int] = []
    rows = np.zeros((0, k))
    for i in order:
        chosen.append(int(i))
        rows = np.concatenate([rows, _demo_rows(cover, int(i), tol)])
        if bec.shape[0] == 0 or (
            rows.shape[0] > 0 and implied(unique_rows(rows, tol), bec, tol).all()
        ):
            return TeachingResult(chosen, [cover.candidates[j] for j in chosen], bec, rows)
    raise ValueError(
        f"all {len(cover.candidates)} candidate demonstrations together do not imply the BEC; "
        "expected them to (give more start states or a longer horizon)"
    )
