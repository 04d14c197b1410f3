"""A random navigation grid world with coloured cells and a linear reward ``R(s) = w . phi(s)``.

Seed 2 (Niekum), "Safe imitation learning": the Bayesian IRL bounds of Brown & Niekum (AAAI 2018)
and the machine teaching of Brown & Niekum (AAAI 2019) are measured on random navigation grids
whose cells each carry one of ``k`` colours; the reward is linear in the colour indicator.

States. ``s = y * width + x`` (``x`` the column, ``y`` the row, 0 = bottom-left).

Features. ``phi(s) in {0, 1}^k`` one-hot: the colour of cell ``s``
(:meth:`FeatureGrid.random` draws each cell's colour uniformly).

Reward. ``R(s) = w . phi(s)`` on states, received in the state the agent leaves. The random
constructor draws ``w`` uniformly on the L1 unit sphere ``{w : |w|_1 = 1}`` (as the papers'
code does), so ``R(s) in [-1, 1]``.

Actions. ``0 up (+y), 1 down (-y), 2 left (-x), 3 right (+x)`` (:data:`ACTIONS`). The intended move
happens with probability ``p_success``; otherwise one of the 3 other moves, uniformly. A move into
a wall leaves the agent where it is. No terminal states.

Start. Uniform over ``start_states`` (``n_starts`` distinct random cells).

Values (infinite horizon, ``0 <= gamma < 1``): ``V^pi = R + gamma P_pi V^pi``,
``Q^pi(s, a) = R(s) + gamma sum_s' P(s'|s, a) V^pi(s')``, ``V* = max_a Q*``.

Feature expectations (Abbeel & Ng 2004, the seed's ``mu(pi) = E[sum_t gamma^t phi(s_t) | pi]``):
per state ``mu^pi(s) = phi(s) + gamma sum_s' P_pi(s, s') mu^pi(s')`` (``(S, k)``, a linear solve),
per state-action ``mu^pi(s, a) = phi(s) + gamma sum_s' P(s'|s, a) mu^pi(s')`` (``(S, A, k)``),
and from the start distribution ``mu(pi) = sum_s d_0(s) mu^pi(s)``; so ``V^pi(s) = w . mu^pi(s)``
and ``Q^pi(s, a) = w . mu^pi(s, a)`` for every ``w``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenarios.mdps.tabular import grid_transitions, solve_values, value_iteration

__all__ = ["ACTIONS", "FeatureGrid", "FeatureGridConfig", "sample_l1_sphere"]

ACTIONS = ("up", "down", "left", "right")
"""Action names, by index."""
_MOVES = np.array([[0, 1], [0, -1], [-1, 0], [1, 0]], dtype=np.int64)  # (dx, dy)


def _check_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def sample_l1_sphere(k: int, rng: np.random.Generator, size: int | None = None) -> np.ndarray:
    """Uniform samples on the L1 unit sphere ``{w in R^k : |w|_1 = 1}``.

    ``|v_i| ~ Exp(1)`` with random signs, ``w = v / |v|_1`` (per orthant ``|w|`` is Dirichlet(1),
    i.e. uniform on the simplex).

    Returns:
        ``(k,)`` if ``size`` is None, else ``(size, k)``.
    """
    k = _check_int("k", k, 1)
    shape = (k,) if size is None else (_check_int("size", size, 1), k)
    v = rng.exponential(1.0, shape) * rng.choice(np.array([-1.0, 1.0]), shape)
    return v / np.abs(v).sum(axis=-1, keepdims=True)


@dataclass(frozen=True)
class FeatureGridConfig:
    """Parameters of a random feature grid (defaults: a small version of the papers' 9 x 9 world)."""

    width: int = 6
    """Number of columns."""
    height: int = 6
    """Number of rows."""
    n_features: int = 4
    """Number of colours ``k``."""
    n_starts: int = 4
    """Number of distinct start cells (the start distribution is uniform over them)."""
    p_success: float = 1.0
    """Probability that the intended move happens; the rest is spread over the 3 other moves."""
    gamma: float = 0.9
    """Discount factor, in [0, 1)."""

    def __post_init__(self) -> None:
        for name in ("width", "height", "n_features", "n_starts"):
            _check_int(name, getattr(self, name), 1)
        if self.width * self.height < 2:
            raise ValueError(f"the grid needs at least 2 cells, got {self.width}x{self.height}")
        if self.n_starts > self.width * self.height:
            raise ValueError(
                f"n_starts must be <= the number of cells {self.width * self.height}, "
                f"got {self.n_starts}"
            )
        if not (0.0 <= float(self.p_success) <= 1.0):
            raise ValueError(f"p_success must be in [0, 1], got {self.p_success!r}")
        if not (0.0 <= float(self.gamma) < 1.0):
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma!r}")


class FeatureGrid:
    """A grid MDP with state features and a linear reward (module docstring).

    Attributes:
        width: columns.
        height: rows.
        features: ``(S, k)`` float64 ``phi(s)``.
        weights: ``(k,)`` float64 the true reward weights ``w``.
        start_states: ``(n0,)`` int, distinct start cells.
        start: ``(S,)`` float64 start distribution, uniform over ``start_states``.
        transitions: ``(S, A, S)`` float64 ``P[s, a, s']``.
        next_state: ``(S, A)`` int, the cell the intended move leads to.
        p_success: probability of the intended move.
        gamma: discount factor in ``[0, 1)``.
    """

    def __init__(
        self,
        width: int,
        height: int,
        features: np.ndarray,
        weights: np.ndarray,
        start_states: np.ndarray,
        p_success: float = 1.0,
        gamma: float = 0.9,
    ) -> None:
        self.width = _check_int("width", width, 1)
        self.height = _check_int("height", height, 1)
        n_s = self.width * self.height
        if n_s < 2:
            raise ValueError(f"the grid needs at least 2 cells, got {width}x{height}")
        phi = np.asarray(features, dtype=np.float64)
        if phi.ndim != 2 or phi.shape[0] != n_s or phi.shape[1] < 1:
            raise ValueError(f"features must have shape ({n_s}, k) with k >= 1, got {phi.shape}")
        if not np.all(np.isfinite(phi)):
            raise ValueError("features must be finite")
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (phi.shape[1],):
            raise ValueError(f"weights must have shape {(phi.shape[1],)}, got {w.shape}")
        if not np.all(np.isfinite(w)):
            raise ValueError("weights must be finite")
        starts = np.asarray(start_states)
        if (
            starts.ndim != 1
            or starts.size < 1
            or not np.issubdtype(starts.dtype, np.integer)
            or starts.min() < 0
            or starts.max() >= n_s
            or np.unique(starts).size != starts.size
        ):
            raise ValueError(
                f"start_states must be a non-empty 1-d array of distinct ints in [0, {n_s}), "
                f"got {starts!r}"
            )
        if not (0.0 <= float(p_success) <= 1.0):
            raise ValueError(f"p_success must be in [0, 1], got {p_success!r}")
        if not (0.0 <= float(gamma) < 1.0):
            raise ValueError(f"gamma must be in [0, 1), got {gamma!r}")
        self.features = phi
        self.weights = w
        self.start_states = starts.astype(np.int64)
        self.p_success = float(p_success)
        self.gamma = float(gamma)
        self.start = np.zeros(n_s)
        self.start[self.start_states] = 1.0 / self.start_states.size
        self.next_state, self.transitions = grid_transitions(
            self.width, self.height, _MOVES, self.p_success
        )
        for arr in (self.features, self.weights, self.start_states, self.start, self.transitions):
            arr.setflags(write=False)

    @classmethod
    def random(
        cls,
        config: FeatureGridConfig,
        rng: np.random.Generator,
        weights: np.ndarray | None = None,
    ) -> FeatureGrid:
        """A random task: uniform colour per cell, ``w`` uniform on the L1 sphere, random starts.

        Args:
            config: sizes and dynamics.
            rng: the only source of randomness.
            weights: ``(k,)`` to use instead of a random ``w``.
        """
        n_s = config.width * config.height
        k = config.n_features
        colours = rng.integers(0, k, n_s)
        phi = np.eye(k)[colours]
        w = sample_l1_sphere(k, rng) if weights is None else weights
        starts = np.sort(rng.choice(n_s, size=config.n_starts, replace=False))
        return cls(config.width, config.height, phi, w, starts, config.p_success, config.gamma)

    # ---------------------------------------------------------------- sizes and rewards

    @property
    def n_states(self) -> int:
        return self.width * self.height

    @property
    def n_actions(self) -> int:
        return len(ACTIONS)

    @property
    def n_features(self) -> int:
        return int(self.features.shape[1])

    def _weights(self, weights: np.ndarray | None) -> np.ndarray:
        if weights is None:
            return self.weights
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (self.n_features,):
            raise ValueError(f"weights must have shape {(self.n_features,)}, got {w.shape}")
        if not np.all(np.isfinite(w)):
            raise ValueError("weights must be finite")
        return w

    def reward(self, weights: np.ndarray | None = None) -> np.ndarray:
        """``(S,)`` ``R(s) = w . phi(s)`` (``w`` = the true weights when None)."""
        return self.features @ self._weights(weights)

    def with_weights(self, weights: np.ndarray) -> FeatureGrid:
        """The same world with other reward weights."""
        return FeatureGrid(
            self.width,
            self.height,
            self.features,
            self._weights(weights),
            self.start_states,
            self.p_success,
            self.gamma,
        )

    # ---------------------------------------------------------------- policies

    def policy_matrix(self, policy: np.ndarray) -> np.ndarray:
        """``(S, A)`` action probabilities of an ``(S,)`` int or ``(S, A)`` stochastic policy.

        Raises:
            ValueError: on a wrong shape, an action out of range, or rows that are not
                distributions.
        """
        s, a = self.n_states, self.n_actions
        pol = np.asarray(policy)
        if pol.shape == (s,) and np.issubdtype(pol.dtype, np.integer):
            if pol.min() < 0 or pol.max() >= a:
                raise ValueError(f"actions must be in [0, {a}), got [{pol.min()}, {pol.max()}]")
            return np.eye(a)[pol]
        if pol.shape != (s, a):
            raise ValueError(
                f"policy must have shape ({s},) (int actions) or ({s}, {a}), got {pol.shape}"
            )
        pol = pol.astype(np.float64)
        if not (np.all(np.isfinite(pol)) and np.all(pol >= 0.0)):
            raise ValueError("a stochastic policy must be finite and >= 0")
        if not np.allclose(pol.sum(axis=1), 1.0, rtol=0.0, atol=1e-9):
            raise ValueError("each row of a stochastic policy must sum to 1")
        return pol

    def policy_transitions(self, policy: np.ndarray) -> np.ndarray:
        """``(S, S)`` ``P_pi``."""
        return np.einsum("sa,sat->st", self.policy_matrix(policy), self.transitions)

    # ---------------------------------------------------------------- values

    def q_from_values(self, values: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """``(S, A)`` ``Q(s, a) = R(s) + gamma sum_s' P(s'|s, a) V(s')`` for ``values (S,)``."""
        return self.reward(weights)[:, None] + self.gamma * (self.transitions @ values)

    def policy_evaluation(
        self, policy: np.ndarray, weights: np.ndarray | None = None
    ) -> np.ndarray:
        """``(S,)`` exact ``V^pi = (I - gamma P_pi)^-1 R``."""
        return solve_values(self.reward(weights), self.policy_transitions(policy), self.gamma)

    def value_iteration(
        self, weights: np.ndarray | None = None, tol: float = 1e-10, max_iter: int = 100_000
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Optimal values by value iteration, ``V <- max_a R + gamma P V`` until the sup-norm
        change is below ``tol``.

        Returns:
            ``V (S,)``, ``Q (S, A)`` and the greedy ``policy (S,)`` (lowest index on ties).

        Raises:
            ValueError: on ``tol <= 0`` or no convergence within ``max_iter``.
        """
        r = self.reward(weights)
        return value_iteration(
            r, self.transitions, self.gamma, tol, _check_int("max_iter", max_iter, 1)
        )

    def policy_iteration(
        self,
        weights: np.ndarray | None = None,
        init_policy: np.ndarray | None = None,
        max_iter: int = 1_000,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact optimal values by policy iteration (a warm start makes it 1-2 linear solves).

        A state switches action only when another is better by more than ``1e-12`` (relative),
        so it terminates despite round-off.

        Returns:
            ``V* (S,)``, ``Q* (S, A)`` and an optimal deterministic ``policy (S,)``.
        """
        w = self._weights(weights)
        n_s = self.n_states
        if init_policy is None:
            pi = np.zeros(n_s, dtype=np.int64)
        else:
            pi = np.asarray(init_policy)
            if pi.shape != (n_s,) or not np.issubdtype(pi.dtype, np.integer):
                raise ValueError(f"init_policy must be ({n_s},) int actions, got {pi.shape}")
            n_a = len(ACTIONS)
            if pi.min() < 0 or pi.max() >= n_a:
                raise ValueError(
                    f"init_policy actions must be in [0, {n_a}), got [{pi.min()}, {pi.max()}]"
                )
            pi = pi.astype(np.int64)
        r = self.reward(w)
        rows = np.arange(n_s)
        for _ in range(_check_int("max_iter", max_iter, 1)):
            p_pi = self.transitions[rows, pi]
            v = solve_values(r, p_pi, self.gamma)
            q = r[:, None] + self.gamma * (self.transitions @ v)
            best = np.argmax(q, axis=1)
            tol = 1e-12 * max(1.0, float(np.max(np.abs(q))))
            improve = q[rows, best] > q[rows, pi] + tol
            if not improve.any():
                return v, q, pi
            pi = np.where(improve, best, pi)
        raise ValueError(f"policy iteration did not converge in {max_iter} iterations")

    def expected_value(self, policy: np.ndarray, weights: np.ndarray | None = None) -> float:
        """``E_{s_0 ~ start}[V^pi(s_0)]``, exact."""
        return float(self.start @ self.policy_evaluation(policy, weights))

    # ---------------------------------------------------------------- feature expectations

    def state_feature_expectations(self, policy: np.ndarray) -> np.ndarray:
        """``(S, k)`` ``mu^pi(s) = (I - gamma P_pi)^-1 Phi``: ``V^pi(s) = w . mu^pi(s)``."""
        return solve_values(self.features, self.policy_transitions(policy), self.gamma)

    def state_action_feature_expectations(self, policy: np.ndarray) -> np.ndarray:
        """``(S, A, k)`` ``mu^pi(s, a) = phi(s) + gamma sum_s' P(s'|s, a) mu^pi(s')``:
        take ``a`` in ``s``, follow ``pi`` after; ``Q^pi(s, a) = w . mu^pi(s, a)``."""
        mu_s = self.state_feature_expectations(policy)
        return self.features[:, None, :] + self.gamma * np.einsum(
            "sat,tk->sak", self.transitions, mu_s
        )

    def feature_expectations(self, policy: np.ndarray) -> np.ndarray:
        """``(k,)`` the seed's ``mu(pi) = E[sum_t gamma^t phi(s_t) | pi]`` from ``start``."""
        return self.start @ self.state_feature_expectations(policy)

    # ---------------------------------------------------------------- demonstrations

    def rollout(
        self,
        policy: np.ndarray,
        start_state: int,
        horizon: int,
        rng: np.random.Generator | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One trajectory ``s_0 = start_state, a_t ~ pi(.|s_t), s_{t+1} ~ P(.|s_t, a_t)``.

        Args:
            policy: ``(S,)`` int or ``(S, A)``.
            start_state: ``s_0``.
            horizon: number of steps ``H``.
            rng: needed unless both the policy and the transitions are deterministic.

        Returns:
            ``states (H,)`` and ``actions (H,)`` ints.
        """
        horizon = _check_int("horizon", horizon, 1)
        if (
            isinstance(start_state, bool)
            or not isinstance(start_state, int | np.integer)
            or not (0 <= int(start_state) < self.n_states)
        ):
            raise ValueError(
                f"start_state must be an int in [0, {self.n_states}), got {start_state!r}"
            )
        pol = self.policy_matrix(policy)
        deterministic = self.p_success == 1.0 and np.all(pol.max(axis=1) == 1.0)
        if rng is None and not deterministic:
            raise ValueError("a stochastic policy or p_success < 1 needs an rng, got None")
        states = np.empty(horizon, dtype=np.int64)
        actions = np.empty(horizon, dtype=np.int64)
        s = int(start_state)
        for t in range(horizon):
            states[t] = s
            if deterministic:
                a = int(np.argmax(pol[s]))
                s = int(self.next_state[s, a])
            else:
                assert rng is not None  # refused above unless the run is deterministic
                a = int(rng.choice(self.n_actions, p=pol[s]))
                s = int(rng.choice(self.n_states, p=self.transitions[s, a]))
            actions[t] = a
        return states, actions

    def trajectory_feature_counts(self, states: np.ndarray) -> np.ndarray:
        """Empirical discounted feature counts ``sum_t gamma^t phi(s_t)``.

        Args:
            states: ``(H,)`` or ``(m, H)`` visited states.

        Returns:
            ``(k,)`` or ``(m, k)``; the mean over trajectories from ``start`` estimates
            :meth:`feature_expectations` (truncated at ``H``).
        """
        st = np.asarray(states)
        if st.ndim not in (1, 2) or not np.issubdtype(st.dtype, np.integer) or st.size == 0:
            raise ValueError(f"states must be a non-empty int array (H,) or (m, H), got {st.shape}")
        if st.min() < 0 or st.max() >= self.n_states:
            raise ValueError(
                f"states must be in [0, {self.n_states}), got [{st.min()}, {st.max()}]"
            )
        disc = self.gamma ** np.arange(st.shape[-1])
        return np.einsum("...t,...tk->...k", disc, self.features[st])
