"""Bayesian Info-Optimal IRL (BIO-IRL): Bayesian IRL for a demonstrator who teaches.

Seed 2 (Niekum), "Bad assumption #4: demonstration data should be treated as i.i.d.", after Brown &
Niekum, "Machine teaching for inverse reinforcement learning: algorithms and applications", AAAI
2019. Bayesian IRL (:mod:`swarm.safety.birl`) scores a reward only by how optimal each shown
``(s, a)`` is under it. A demonstrator who *teaches* also chooses *which* demonstrations to show:
the ones that pin the reward down fastest (SCOT, :mod:`teachers.machine_teaching`). BIO-IRL
"prefers rewards that imply the expert is both behaviorally optimal and (approximately)
information-optimal":

    P(D | R) ∝ P_info(D | R) · prod_{(s, a) in D} P((s, a) | R),
    P_info(D | R) ∝ exp(-lambda · infoGap(D, R))

with the softmax demonstrator ``P((s, a) | R) = exp(c Q*(s, a)) / sum_b exp(c Q*(s, b))`` of
:func:`swarm.safety.birl.demo_log_likelihood`. ``D`` is a list of ``N`` trajectories.

infoGap (:func:`info_gap`; the seed: "N-demo remaining volume" against "N-optimal remaining
volume", "ideally purple / (red + blue); approx: greedy hyperplane matching + angular distance").
For a candidate ``w``:

1. ``pi_w``, an optimal policy under ``w`` (exact policy iteration), and its state-action feature
   expectations ``mu_w(s, a)``;
2. the demonstrations' half-spaces, Corollary 1: unit normals ``mu_w(s, a) - mu_w(s, b)`` for every
   ``(s, a)`` in ``D`` and every ``b`` (trivial ones dropped), duplicates dropped
   (:func:`teachers.machine_teaching.unique_rows`) and reduced to the non-redundant ones
   (:func:`teachers.machine_teaching.remove_redundant_constraints`): the facets of
   ``BEC(D | pi_w)``, the "N-demo remaining volume";
3. the teaching set SCOT would show under ``w`` with the same ``N``: SCOT's greedy set cover of the
   non-redundant half-spaces of ``BEC(pi_w)`` by candidate trajectories of ``pi_w`` (``horizon``
   steps from each of ``starts``), stopped after ``N`` picks (or earlier, when everything is
   covered), i.e. :func:`teachers.machine_teaching.scot` with ``policy=pi_w, max_demos=N``
   (computed once per policy by :func:`teachers.machine_teaching.scot_cover`); the facets of its
   ``BEC(D*_N | pi_w)``, computed as in step 2, are the "N-optimal remaining volume";
4. greedy hyperplane matching (:func:`greedy_matching`): repeatedly pair the demonstration facet
   and the teaching facet with the smallest angle ``theta(a, b) = 2 atan2(|a - b|, |a + b|)``
   (``arccos(a . b)``, computed without its round-off at 0) among those not yet paired, until one
   side is used up;
5. ``infoGap = (sum of the paired angles + (pi / 2) · #unpaired facets) / max(n_D, n_T)``, the
   mean angular distance in radians per facet of the larger set (:func:`matching_gap`); an
   unpaired facet counts as orthogonal, ``pi / 2``; ``infoGap = 0`` when both sets are empty. It
   lies in ``[0, pi]`` and is 0 when ``D``'s facets are exactly the teaching set's.

Everything in steps 1-5 depends on ``w`` only through ``pi_w``, so :class:`TeachingModel` caches
per policy (MCMC chains revisit the same policy many times).

Redundancy is SCOT's test (:func:`teachers.machine_teaching.remove_redundant_constraints`: by
Farkas' lemma ``c . w >= 0`` is implied by ``C w >= 0`` exactly when ``c`` is a non-negative
combination of the rows of ``C``, tested by non-negative least squares, residual ``<= tol``).

The likelihood is not normalised over ``D``: ``P_info``'s normaliser ``sum_D exp(-lambda
infoGap(D, R))`` depends on ``R`` and is dropped, as the seed's ``∝`` does. ``lambda = 0`` gives
back the i.i.d. BIRL likelihood exactly (and :class:`BIOIRL` then draws the same chain as
:class:`swarm.safety.birl.PolicyWalkBIRL` from the same generator).

Sampler (:class:`BIOIRL`): PolicyWalkBIRL's Metropolis-Hastings on the L1 sphere (lifted ``v``,
target ``exp(-|v|_1) P(D | v / |v|_1)``, Gaussian step, policy iteration warm-started from the
current sample's policy) with the BIO log-likelihood. Deterministic moves only
(``p_success = 1``): the teaching set of a reward must be a function of it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from scenarios.mdps.feature_grid import FeatureGrid
from swarm.checks import check_number
from swarm.safety._checks import check_int, check_rng
from swarm.safety.birl import PolicyWalkBIRL, demo_log_likelihood, demo_pairs, policy_walk
from teachers.machine_teaching import (
    ScotCover,
    demo_constraints,
    remove_redundant_constraints,
    scot_cover,
    unique_rows,
)

__all__ = [
    "BIOIRL",
    "TeachingModel",
    "angles",
    "bio_log_likelihood",
    "greedy_matching",
    "info_gap",
    "matching_gap",
]

UNMATCHED_ANGLE = math.pi / 2
"""The angle an unpaired facet counts for in :func:`matching_gap` (orthogonal)."""

Trajectory = tuple[np.ndarray, np.ndarray]


UNIT_ATOL = 1e-9
"""How far from 1 the norm of a row given to :func:`angles` may be."""


def _check_rows(rows: np.ndarray, name: str, k: int | None = None) -> np.ndarray:
    """``(n, k)`` finite unit rows (the angle formula holds for unit vectors only)."""
    arr = np.asarray(rows, dtype=np.float64)
    if arr.ndim != 2 or (k is not None and arr.shape[1] != k):
        want = "(n, k)" if k is None else f"(n, {k})"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {int(np.sum(~np.isfinite(arr)))} non-finite")
    if arr.shape[0]:
        norms = np.linalg.norm(arr, axis=1)
        if np.abs(norms - 1.0).max() > UNIT_ATOL:
            raise ValueError(
                f"{name} must have unit rows (norm 1 within {UNIT_ATOL:g}), got norms in "
                f"[{norms.min():.6g}, {norms.max():.6g}]"
            )
    return arr


def _check_starts(starts: object, n_states: int) -> np.ndarray | None:
    """The teacher's candidate start states as int64, or None (every state)."""
    if starts is None:
        return None
    st = np.asarray(starts)
    if (
        st.ndim != 1
        or st.size == 0
        or not np.issubdtype(st.dtype, np.integer)
        or st.min() < 0
        or st.max() >= n_states
    ):
        raise ValueError(
            f"starts must be a non-empty 1-d int array of states in [0, {n_states}), got {starts!r}"
        )
    return st.astype(np.int64)


def _check_grid(grid: object) -> FeatureGrid:
    if not isinstance(grid, FeatureGrid):
        raise ValueError(f"grid must be a FeatureGrid, got {type(grid).__name__}")
    return grid


def _check_tol(tol: object) -> float:
    return check_number("tol", tol)


def angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(n_a, n_b)`` angles in radians between the unit rows of ``a (n_a, k)`` and ``b (n_b, k)``.

    ``2 atan2(|a - b|, |a + b|)``: equal to ``arccos(a . b)`` for unit vectors, exactly 0 for equal
    rows and accurate near 0 and ``pi`` (``arccos`` of a rounded dot product is not).

    Raises:
        ValueError: not 2-d, different ``k``, not finite, or a row whose norm is not 1 (within
            :data:`UNIT_ATOL`).
    """
    a = _check_rows(a, "a")
    b = _check_rows(b, "b", a.shape[1])
    diff = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    summ = np.linalg.norm(a[:, None, :] + b[None, :, :], axis=2)
    return 2.0 * np.arctan2(diff, summ)


def greedy_matching(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Greedy hyperplane matching: repeatedly pair the closest (smallest angle) unpaired rows.

    Ties are broken by row-major order of ``(i, j)``. Greedy, not an optimal assignment: its total
    angle can exceed the smallest one (the seed's "approx").

    Args:
        a: ``(n_a, k)`` unit normals.
        b: ``(n_b, k)`` unit normals.

    Returns:
        ``(min(n_a, n_b), 2)`` int ``(i, j)`` pairs, in the order they were made.
    """
    ang = angles(a, b)
    n_a, n_b = ang.shape
    free_a = np.ones(n_a, dtype=bool)
    free_b = np.ones(n_b, dtype=bool)
    pairs: list[tuple[int, int]] = []
    for flat in np.argsort(ang, axis=None, kind="stable"):
        i, j = divmod(int(flat), n_b)
        if free_a[i] and free_b[j]:
            pairs.append((i, j))
            free_a[i] = free_b[j] = False
            if len(pairs) == min(n_a, n_b):
                break
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


def matching_gap(a: np.ndarray, b: np.ndarray) -> float:
    """``(sum of greedily paired angles + (pi/2) #unpaired) / max(n_a, n_b)``; 0 if both empty.

    Args:
        a: ``(n_a, k)`` unit normals (the demonstrations' facets).
        b: ``(n_b, k)`` unit normals (the teaching set's facets).

    Returns:
        The mean angular distance per facet, in radians, in ``[0, pi]``.
    """
    a = _check_rows(a, "a")
    b = _check_rows(b, "b", a.shape[1])
    n = max(a.shape[0], b.shape[0])
    if n == 0:
        return 0.0
    pairs = greedy_matching(a, b)
    paired = float(angles(a, b)[pairs[:, 0], pairs[:, 1]].sum()) if pairs.size else 0.0
    return (paired + UNMATCHED_ANGLE * (n - pairs.shape[0])) / n


def _pairs_of(trajectories: Sequence[Trajectory]) -> np.ndarray:
    states = np.concatenate([np.asarray(s) for s, _ in trajectories])
    actions = np.concatenate([np.asarray(a) for _, a in trajectories])
    return demo_pairs(states, actions)


def _check_trajectories(trajectories: object, n_states: int, n_actions: int) -> list[Trajectory]:
    if not isinstance(trajectories, list | tuple) or len(trajectories) == 0:
        raise ValueError(
            "trajectories must be a non-empty list of (states (H,), actions (H,)) int arrays, "
            f"got {type(trajectories).__name__}"
            + (" of length 0" if isinstance(trajectories, list | tuple) else "")
        )
    out: list[Trajectory] = []
    for i, item in enumerate(trajectories):
        if not isinstance(item, tuple | list) or len(item) != 2:
            raise ValueError(f"trajectory {i} must be a (states, actions) pair, got {item!r}")
        st, ac = np.asarray(item[0]), np.asarray(item[1])
        if st.ndim != 1 or st.shape != ac.shape or st.size == 0:
            raise ValueError(
                f"trajectory {i} must have states and actions of the same shape (H,) with H >= 1, "
                f"got {st.shape} and {ac.shape}"
            )
        if not (np.issubdtype(st.dtype, np.integer) and np.issubdtype(ac.dtype, np.integer)):
            raise ValueError(f"trajectory {i} must hold ints, got dtypes {st.dtype} and {ac.dtype}")
        if st.min() < 0 or st.max() >= n_states or ac.min() < 0 or ac.max() >= n_actions:
            raise ValueError(
                f"trajectory {i} must have states in [0, {n_states}) and actions in "
                f"[0, {n_actions}), got states [{st.min()}, {st.max()}] and actions "
                f"[{ac.min()}, {ac.max()}]"
            )
        out.append((st.astype(np.int64), ac.astype(np.int64)))
    return out


class TeachingModel:
    """An information-optimal (SCOT) teacher's choice under each policy of one world, cached.

    Per distinct policy (the cache key) it holds SCOT's
    :class:`teachers.machine_teaching.ScotCover` (``mu^pi(s, a)``, the non-redundant ``BEC(pi)``
    facets, the candidate trajectories, ``horizon`` steps of ``pi`` from each of ``starts``, and
    the greedy cover order); per number ``N`` of demonstrations the facets of the first ``N``
    picks. Solving a new policy is the cost of BIO-IRL over BIRL; ``n_solves`` and
    ``solve_seconds`` measure it.

    Attributes:
        grid: the world (deterministic moves).
        horizon: steps per candidate trajectory.
        starts: candidate start states, or None for every state.
        tol: matching and redundancy tolerance.
        n_solves: policies solved so far (cache misses).
        solve_seconds: wall-clock time spent solving them.
    """

    def __init__(
        self,
        grid: FeatureGrid,
        horizon: int,
        starts: np.ndarray | None = None,
        tol: float = 1e-7,
    ) -> None:
        _check_grid(grid)
        if grid.p_success != 1.0:
            raise ValueError(
                "BIO-IRL needs deterministic moves (p_success 1.0), so that the teaching set of "
                f"a reward is a function of it; got p_success {grid.p_success}"
            )
        self.grid = grid
        self.horizon = check_int("horizon", horizon, 1)
        self.starts = _check_starts(starts, grid.n_states)
        self.tol = _check_tol(tol)
        self.n_solves = 0
        self.solve_seconds = 0.0
        self._cache: dict[bytes, tuple[ScotCover, dict[int, np.ndarray]]] = {}

    def _policy(self, policy: np.ndarray) -> np.ndarray:
        pi = np.asarray(policy)
        n_s, n_a = self.grid.n_states, self.grid.n_actions
        if pi.shape != (n_s,) or not np.issubdtype(pi.dtype, np.integer):
            raise ValueError(f"policy must be ({n_s},) int actions, got {pi.shape} {pi.dtype}")
        if pi.min() < 0 or pi.max() >= n_a:
            raise ValueError(f"policy actions must be in [0, {n_a}), got [{pi.min()}, {pi.max()}]")
        return pi.astype(np.int64)

    def _entry(self, pi: np.ndarray) -> tuple[ScotCover, dict[int, np.ndarray]]:
        """SCOT's cover under ``pi`` and its teaching facets per ``N`` so far (cached)."""
        key = pi.tobytes()
        entry = self._cache.get(key)
        if entry is None:
            t0 = time.perf_counter()
            cover = scot_cover(self.grid, self.horizon, self.starts, tol=self.tol, policy=pi)
            entry = (cover, {})
            self.solve_seconds += time.perf_counter() - t0
            self.n_solves += 1
            self._cache[key] = entry
        return entry

    def teaching_set(self, policy: np.ndarray, n_demos: int) -> list[Trajectory]:
        """The first ``n_demos`` picks of SCOT's greedy cover under ``policy`` (fewer when the
        cover is complete sooner), as ``(states (H,), actions (H,))`` trajectories."""
        cover = self._entry(self._policy(policy))[0]
        n = check_int("n_demos", n_demos, 1)
        return [cover.candidates[i] for i in cover.order[:n]]

    def teaching_order(self, policy: np.ndarray) -> list[int]:
        """SCOT's greedy picks under ``policy``: indices into the candidates (the states of
        ``starts``, or every state), in order."""
        return list(self._entry(self._policy(policy))[0].order)

    def demo_normals(self, policy: np.ndarray, trajectories: Sequence[Trajectory]) -> np.ndarray:
        """``(m, k)`` facets of ``BEC(D | pi)`` (module docstring, step 2)."""
        pi = self._policy(policy)
        trajs = _check_trajectories(trajectories, self.grid.n_states, self.grid.n_actions)
        return self._normals(self._entry(pi)[0], _pairs_of(trajs))

    def _normals(self, cover: ScotCover, pairs: np.ndarray) -> np.ndarray:
        rows = demo_constraints(cover.mu, pairs)
        return remove_redundant_constraints(unique_rows(rows, self.tol), self.tol)

    def teaching_normals(self, policy: np.ndarray, n_demos: int) -> np.ndarray:
        """``(m, k)`` facets of ``BEC(D*_N | pi)`` for SCOT's first ``N = n_demos`` picks."""
        pi = self._policy(policy)
        n = check_int("n_demos", n_demos, 1)
        cover, facets = self._entry(pi)
        n = min(n, max(len(cover.order), 1))
        if n not in facets:
            chosen = [cover.candidates[i] for i in cover.order[:n]]
            if chosen:
                facets[n] = self._normals(cover, _pairs_of(chosen))
            else:
                facets[n] = np.zeros((0, self.grid.n_features))
        return facets[n]

    def info_gap(self, policy: np.ndarray, trajectories: Sequence[Trajectory]) -> float:
        """infoGap of the ``N`` trajectories under ``policy`` (module docstring, steps 2-5)."""
        trajs = _check_trajectories(trajectories, self.grid.n_states, self.grid.n_actions)
        return self._gap(self._policy(policy), trajs, _pairs_of(trajs))

    def _gap(self, pi: np.ndarray, trajs: list[Trajectory], pairs: np.ndarray) -> float:
        a = self._normals(self._entry(pi)[0], pairs)
        b = self.teaching_normals(pi, len(trajs))
        return matching_gap(a, b)


def info_gap(
    grid: FeatureGrid,
    trajectories: Sequence[Trajectory],
    weights: np.ndarray,
    horizon: int | None = None,
    starts: np.ndarray | None = None,
    tol: float = 1e-7,
) -> float:
    """``infoGap(D, w)`` (module docstring) for ``N = len(trajectories)`` trajectories.

    Args:
        grid: the world (deterministic moves).
        trajectories: ``N >= 1`` pairs ``(states (H,), actions (H,))`` of ints.
        weights: ``(k,)`` the candidate reward ``w``.
        horizon: SCOT's candidate length; None means the longest given trajectory.
        starts: SCOT's candidate start states; None means every state.
        tol: matching and redundancy tolerance.

    Returns:
        The mean angular distance in radians, in ``[0, pi]``.
    """
    _check_grid(grid)
    trajs = _check_trajectories(trajectories, grid.n_states, grid.n_actions)
    h = max(s.size for s, _ in trajs) if horizon is None else horizon
    model = TeachingModel(grid, h, starts, tol)
    pi = grid.policy_iteration(weights)[2]
    return model.info_gap(pi, trajs)


def bio_log_likelihood(
    grid: FeatureGrid,
    trajectories: Sequence[Trajectory],
    weights: np.ndarray,
    lam: float,
    c: float,
    horizon: int | None = None,
    starts: np.ndarray | None = None,
    tol: float = 1e-7,
) -> float:
    """``log P(D | w) = -lambda infoGap(D, w) + sum_{(s, a) in D} log softmax_a(c Q*(s, .; w))``,
    up to a constant; the ``(s, a)`` pairs are the trajectories' distinct pairs
    (:func:`swarm.safety.birl.demo_pairs`), as BIRL's. ``lam = 0`` is BIRL's likelihood exactly
    (infoGap is then not computed)."""
    lam = check_number("lam", lam, strict=False)
    _check_grid(grid)
    trajs = _check_trajectories(trajectories, grid.n_states, grid.n_actions)
    _, q, pi = grid.policy_iteration(weights)
    ll = demo_log_likelihood(q, _pairs_of(trajs), c)
    if lam == 0.0:
        return ll
    h = max(s.size for s, _ in trajs) if horizon is None else horizon
    return ll - lam * TeachingModel(grid, h, starts, tol).info_gap(pi, trajs)


class BIOIRL(PolicyWalkBIRL):
    """BIO-IRL posterior samples by Metropolis-Hastings on the L1 sphere (module docstring).

    The chain is :class:`swarm.safety.birl.PolicyWalkBIRL`'s, step for step and draw for draw,
    with the BIO log-likelihood; :meth:`evd_samples` is inherited.

    Hyperparameters:
        lam: ``lambda >= 0``, the weight of infoGap (0: i.i.d. BIRL); 2 by default, the value
            chosen on tuning tasks (``docs/bio_irl.md``).
        c: demonstrator confidence in the softmax likelihood, > 0.
        horizon: the teacher's candidate trajectory length; None means the longest given one.
        starts: the teacher's candidate start states; None means every state.
        n_samples: posterior samples kept, >= 1.
        step: standard deviation of the Gaussian proposal step in the lifted space, > 0.
        burn: chain steps discarded first, >= 0.
        thin: keep every ``thin``-th step after the burn-in, >= 1.
        tol: matching and redundancy tolerance of infoGap, > 0.

    Attributes (after :meth:`fit`):
        samples_: ``(n_samples, k)`` posterior weights, each with ``|w|_1 = 1``.
        log_likelihoods_: ``(n_samples,)`` BIO ``log P(D | w_i)`` (up to a constant).
        demo_log_likelihoods_: ``(n_samples,)`` the softmax part alone.
        info_gaps_: ``(n_samples,)`` ``infoGap(D, w_i)`` (NaN when ``lam = 0``: not computed).
        optimal_values_: ``(n_samples,)`` ``E_{s_0}[V*(s_0; w_i)]``.
        policies_: ``(n_samples, S)`` an optimal policy of each sample.
        acceptance_rate_: share of accepted proposals over the whole chain.
        map_weights_: ``(k,)`` the visited weights with the highest posterior density.
        teaching_: the :class:`TeachingModel` used (its ``n_solves`` and ``solve_seconds``
            measure the cost of the teaching sets); None when ``lam = 0``.
        n_policies_: distinct policies whose infoGap the chain computed (0 when ``lam = 0``).
        n_gap_calls_: infoGap requests, one per evaluated state of the chain (cache hits
            included).
        grid_: the world it was fitted on.
    """

    def __init__(
        self,
        lam: float = 2.0,
        c: float = 50.0,
        horizon: int | None = None,
        starts: np.ndarray | None = None,
        n_samples: int = 500,
        step: float = 0.3,
        burn: int = 200,
        thin: int = 4,
        tol: float = 1e-7,
    ) -> None:
        super().__init__(c=c, n_samples=n_samples, step=step, burn=burn, thin=thin)
        self.lam = lam
        self.horizon = horizon
        self.starts = starts
        self.tol = tol

    def fit(  # type: ignore[override]
        self,
        grid: FeatureGrid,
        trajectories: Sequence[Trajectory],
        rng: np.random.Generator,
        teaching: TeachingModel | None = None,
    ) -> BIOIRL:
        """Run the chain on ``N`` demonstrated trajectories of ``grid``.

        Only ``grid``'s dynamics, features and start distribution are used, never its weights.

        Args:
            grid: the world (deterministic moves when ``lam > 0``).
            trajectories: ``N >= 1`` pairs ``(states (H,), actions (H,))`` of ints.
            rng: the chain's only source of randomness.
            teaching: a :class:`TeachingModel` of this world with this ``horizon``, ``starts``
                and ``tol`` to reuse (its cache carries over between fits on the same world);
                None builds one.

        Returns:
            ``self``.

        Raises:
            ValueError: a bad hyperparameter, bad trajectories, stochastic moves with
                ``lam > 0``, a ``teaching`` model of another world or setting, or ``rng`` not a
                ``numpy.random.Generator``.
        """
        check_rng(rng)
        _check_grid(grid)
        lam = check_number("lam", self.lam, strict=False)
        c = check_number("c", self.c)
        n_samples, step, burn, thin = self._chain_params()
        if self.horizon is not None:
            check_int("horizon", self.horizon, 1)
        _check_starts(self.starts, grid.n_states)
        _check_tol(self.tol)
        trajs = _check_trajectories(trajectories, grid.n_states, grid.n_actions)
        pairs = _pairs_of(trajs)
        model: TeachingModel | None = None
        if lam > 0.0:
            h = max(s.size for s, _ in trajs) if self.horizon is None else self.horizon
            if teaching is None:
                model = TeachingModel(grid, h, self.starts, self.tol)
            else:
                _check_teaching(teaching, grid, h, self.starts, self.tol)
                model = teaching

        gaps_seen: dict[bytes, float] = {}  # infoGap per policy, for this D
        calls = 0

        def gap(pi: np.ndarray) -> float:
            if model is None:
                return math.nan
            key = pi.tobytes()
            nonlocal calls
            calls += 1
            if key not in gaps_seen:
                gaps_seen[key] = model._gap(pi, trajs, pairs)
            return gaps_seen[key]

        def log_lik(w: np.ndarray, q: np.ndarray, pi: np.ndarray) -> float:
            dll = demo_log_likelihood(q, pairs, c)
            return dll if model is None else dll - lam * gap(pi)

        chain = policy_walk(grid, log_lik, rng, n_samples, step, burn, thin, keep_q=True)
        self._store(grid, chain)
        # the two terms of each kept sample (cached per policy: no new solve)
        self.demo_log_likelihoods_ = np.array(
            [demo_log_likelihood(q, pairs, c) for q in chain.q_values]  # type: ignore[union-attr]
        )
        self.info_gaps_ = np.array(
            [math.nan if model is None else gaps_seen[pi.tobytes()] for pi in chain.policies]
        )
        self.teaching_ = model
        self.n_policies_ = len(gaps_seen)
        self.n_gap_calls_ = calls
        return self


def _check_teaching(
    teaching: object,
    grid: FeatureGrid,
    horizon: int,
    starts: np.ndarray | None,
    tol: float,
) -> None:
    if not isinstance(teaching, TeachingModel):
        raise ValueError(f"teaching must be a TeachingModel, got {type(teaching).__name__}")
    same_world = teaching.grid is grid or (
        teaching.grid.gamma == grid.gamma
        and np.array_equal(teaching.grid.features, grid.features)
        and np.array_equal(teaching.grid.transitions, grid.transitions)
    )
    want_starts = None if starts is None else np.asarray(starts, dtype=np.int64)
    same_starts = (teaching.starts is None and want_starts is None) or (
        teaching.starts is not None
        and want_starts is not None
        and np.array_equal(teaching.starts, want_starts)
    )
    if not same_world or teaching.horizon != horizon or not same_starts or teaching.tol != tol:
        raise ValueError(
            f"teaching must be a TeachingModel of this world with horizon {horizon}, starts "
            f"{starts!r} and tol {tol}, got one with horizon {teaching.horizon}, starts "
            f"{teaching.starts!r} and tol {teaching.tol}"
            + ("" if same_world else " of another world")
        )
