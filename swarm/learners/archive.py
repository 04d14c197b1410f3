"""In-memory archive U_t of a robot: policies, their descriptors, and ordering constraints.

APRIL (seed 1, "Preference-based Policy Return Estimate") learns from an archive

    U_t = {{pi_1, ..., pi_t}; {ordering constraints pi_i1 < pi_i2}}

with every policy pi represented by its controller parameters ``theta`` (R^D) and its behavioral
descriptor ``phi`` (R^d). This module is that archive in memory: arrays in, arrays out, every
input validated at the boundary. The durable (SQLite) archive lives in another module and uses
:meth:`Archive.to_arrays` / :meth:`Archive.from_arrays` as its interface.

Conventions:

* A policy is addressed by its index (``0 .. n - 1``, in insertion order) and carries a unique
  string ``policy_id`` (the ``policy`` field of a protocol ``Demonstration``).
* ``theta`` may be ``None`` for a policy known only by its descriptor (e.g. a constraint gossiped
  by a neighbouring robot: the wire carries descriptors, not controller weights). Its row of
  ``thetas`` is then NaN and ``has_theta`` is False.
* A constraint ``(winner, loser)`` reads "winner is preferred over loser" and carries the id of
  the teacher whose verdict it is and a weight in (0, 1] (the confidence the robot gives it).
  Conflicting and repeated constraints are allowed: teachers err.
* A tie ``(i, j)`` records a ``tie`` verdict, with a teacher id and a weight in (0, 1].
* ``best`` is APRIL's current best policy pi_t, maintained explicitly: ``None`` until set; by
  default :meth:`add_constraint` moves it to the winner when the loser was the current best (the
  candidate beat pi_t) or when no best is set yet. :meth:`set_best` overrides it.
"""

from __future__ import annotations

import operator
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Archive"]

_ARRAY_KEYS = (
    "thetas",
    "descriptors",
    "has_theta",
    "policy_ids",
    "constraints",
    "weights",
    "constraint_teachers",
    "ties",
    "tie_weights",
    "tie_teachers",
    "best",
    "theta_dim",
    "descriptor_dim",
)


def _frozen(a: NDArray[Any]) -> NDArray[Any]:
    a.setflags(write=False)
    return a


def _as_vector(x: ArrayLike, name: str, dim: int | None) -> NDArray[np.float64]:
    try:
        v = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real vector, got {x!r}") from exc
    if v.ndim != 1:
        want = f"({dim},)" if dim is not None else "(dim,)"
        raise ValueError(f"{name} must have shape {want}, got {v.shape}")
    if dim is not None and v.shape[0] != dim:
        raise ValueError(f"{name} must have shape {(dim,)}, got {v.shape}")
    if v.shape[0] == 0:
        raise ValueError(f"{name} must have at least one component, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {v}")
    return v.copy()


def _as_weight(weight: float, name: str) -> float:
    try:
        w = float(weight)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number in (0, 1], got {weight!r}") from exc
    if not (0.0 < w <= 1.0):  # also rejects NaN
        raise ValueError(f"{name} must be in (0, 1], got {weight!r}")
    return w


def _check_no_nul(text: str, name: str) -> None:
    # numpy's str_ arrays (to_arrays) drop trailing NUL characters: "p\x00" would come back "p"
    if "\x00" in text:
        raise ValueError(f"{name} must not contain NUL characters, got {text!r}")


def _check_teacher(teacher: object) -> None:
    if not isinstance(teacher, str):
        raise ValueError(f"teacher must be a str, got {teacher!r}")
    _check_no_nul(teacher, "teacher")


def _as_dim(value: int | None, name: str) -> int | None:
    if value is None:
        return None
    try:
        dim = operator.index(value)
    except TypeError as exc:
        raise ValueError(f"{name} must be a positive integer or None, got {value!r}") from exc
    if dim < 1:
        raise ValueError(f"{name} must be a positive integer or None, got {value!r}")
    return dim


class Archive:
    """A robot's policies, descriptors and ordering constraints (APRIL's U_t), in memory.

    Attributes (read-only arrays, recomputed after each change):
        thetas: (n, D) float64 controller parameters; NaN rows where ``has_theta`` is False.
        descriptors: (n, d) float64 behavioral descriptors phi.
        has_theta: (n,) bool, whether the policy's controller parameters are known.
        policy_ids: tuple of n unique strings.
        constraints: (m, 2) int64, row l = (winner, loser) policy indices.
        weights: (m,) float64 in (0, 1], one per constraint.
        constraint_teachers: tuple of m teacher ids.
        ties: (k, 2) int64 policy index pairs judged equivalent.
        tie_weights: (k,) float64 in (0, 1].
        tie_teachers: tuple of k teacher ids.
        best: index of the current best policy pi_t, or None.

    Args:
        theta_dim: D, or None to take it from the first policy added with a theta.
        descriptor_dim: d, or None to take it from the first policy added.
    """

    def __init__(self, theta_dim: int | None = None, descriptor_dim: int | None = None) -> None:
        self._theta_dim = _as_dim(theta_dim, "theta_dim")
        self._descriptor_dim = _as_dim(descriptor_dim, "descriptor_dim")
        self._thetas: list[NDArray[np.float64] | None] = []
        self._descriptors: list[NDArray[np.float64]] = []
        self._ids: list[str] = []
        self._index_of: dict[str, int] = {}
        self._pairs: list[tuple[int, int]] = []
        self._weights: list[float] = []
        self._teachers: list[str] = []
        self._tie_pairs: list[tuple[int, int]] = []
        self._tie_weights: list[float] = []
        self._tie_teachers: list[str] = []
        self._best: int | None = None
        self._cache: dict[str, NDArray[Any]] = {}

    # ----------------------------------------------------------------------------- mutation

    def add_policy(
        self, theta: ArrayLike | None, phi: ArrayLike, policy_id: str | None = None
    ) -> int:
        """Store a policy and return its index.

        Args:
            theta: (D,) controller parameters, or None if only the descriptor is known.
            phi: (d,) behavioral descriptor.
            policy_id: unique name; defaults to ``str(index)``.

        Returns:
            The new policy's index.

        Raises:
            ValueError: on a shape mismatch, non-finite values, a duplicate id, or a None theta
                while D is still unknown.
        """
        index = len(self._descriptors)
        phi_v = _as_vector(phi, "phi", self._descriptor_dim)
        if theta is None:
            if self._theta_dim is None:
                raise ValueError(
                    "theta may be None only once theta_dim is known (pass theta_dim to Archive() "
                    "or add a policy with a theta first), got theta=None with theta_dim=None"
                )
            theta_v = None
        else:
            theta_v = _as_vector(theta, "theta", self._theta_dim)
        if policy_id is None:
            policy_id = str(index)
        if not isinstance(policy_id, str):
            raise ValueError(f"policy_id must be a str or None, got {policy_id!r}")
        _check_no_nul(policy_id, "policy_id")
        if policy_id in self._index_of:
            raise ValueError(
                f"policy_id must be unique, got {policy_id!r} already used by policy "
                f"{self._index_of[policy_id]}"
            )
        if self._descriptor_dim is None:
            self._descriptor_dim = phi_v.shape[0]
        if theta_v is not None and self._theta_dim is None:
            self._theta_dim = theta_v.shape[0]
        self._thetas.append(theta_v)
        self._descriptors.append(phi_v)
        self._ids.append(policy_id)
        self._index_of[policy_id] = index
        self._cache.clear()
        return index

    def add_constraint(
        self,
        winner: int,
        loser: int,
        teacher: str = "",
        weight: float = 1.0,
        *,
        update_best: bool = True,
    ) -> int:
        """Record "policy ``winner`` is preferred over policy ``loser``" and return its index.

        Args:
            winner: index of the preferred policy.
            loser: index of the other policy.
            teacher: id of the teacher whose verdict this is.
            weight: confidence in (0, 1].
            update_best: if True, ``best`` becomes ``winner`` when ``loser`` is the current best or
                no best is set yet (APRIL: pi_{t+1} replaces pi_t when the teacher prefers it).

        Returns:
            The constraint's index l (row of ``constraints``).
        """
        w_idx = self._check_index(winner, "winner")
        l_idx = self._check_index(loser, "loser")
        if w_idx == l_idx:
            raise ValueError(
                f"a constraint needs two different policies, got winner == loser == {w_idx}"
            )
        _check_teacher(teacher)
        w = _as_weight(weight, "weight")
        self._pairs.append((w_idx, l_idx))
        self._weights.append(w)
        self._teachers.append(teacher)
        if update_best and (self._best is None or self._best == l_idx):
            self._best = w_idx
        self._cache.clear()
        return len(self._pairs) - 1

    def add_tie(self, i: int, j: int, teacher: str = "", weight: float = 1.0) -> int:
        """Record "policies ``i`` and ``j`` are equivalent" and return the tie's index.

        Ties never move ``best``.
        """
        i_idx = self._check_index(i, "i")
        j_idx = self._check_index(j, "j")
        if i_idx == j_idx:
            raise ValueError(f"a tie needs two different policies, got i == j == {i_idx}")
        _check_teacher(teacher)
        w = _as_weight(weight, "weight")
        self._tie_pairs.append((i_idx, j_idx))
        self._tie_weights.append(w)
        self._tie_teachers.append(teacher)
        self._cache.clear()
        return len(self._tie_pairs) - 1

    def add_verdict(
        self,
        i: int,
        j: int,
        verdict: str,
        teacher: str = "",
        weight: float = 1.0,
        *,
        update_best: bool = True,
    ) -> None:
        """Record a teacher's verdict about the pair ``(i, j)``: ``a`` prefers ``i``, ``b``
        prefers ``j`` (`add_constraint`, ``update_best`` as there), ``tie`` is `add_tie`,
        ``skip`` records nothing.

        Raises:
            ValueError: an unknown verdict (or what `add_constraint` / `add_tie` refuse).
        """
        if verdict == "a":
            self.add_constraint(i, j, teacher, weight, update_best=update_best)
        elif verdict == "b":
            self.add_constraint(j, i, teacher, weight, update_best=update_best)
        elif verdict == "tie":
            self.add_tie(i, j, teacher, weight)
        elif verdict == "skip":
            # records nothing, but a skip about policies that are not stored is a caller's error
            self._check_index(i, "i")
            self._check_index(j, "j")
        else:
            raise ValueError(f"verdict must be one of a, b, tie, skip, got {verdict!r}")

    def set_best(self, index: int | None) -> None:
        """Set the current best policy pi_t (None clears it)."""
        self._best = None if index is None else self._check_index(index, "best")

    # ------------------------------------------------------------------------------- access

    def __len__(self) -> int:
        return len(self._descriptors)

    @property
    def n_constraints(self) -> int:
        """m, the number of ordering constraints."""
        return len(self._pairs)

    @property
    def n_ties(self) -> int:
        """k, the number of ties."""
        return len(self._tie_pairs)

    @property
    def theta_dim(self) -> int | None:
        """D, or None while unknown."""
        return self._theta_dim

    @property
    def descriptor_dim(self) -> int | None:
        """d, or None while unknown."""
        return self._descriptor_dim

    @property
    def best(self) -> int | None:
        """Index of the current best policy pi_t, or None."""
        return self._best

    @property
    def thetas(self) -> NDArray[np.float64]:
        """(n, D) controller parameters (NaN rows for descriptor-only policies)."""
        if "thetas" not in self._cache:
            dim = self._theta_dim or 0
            out = np.full((len(self._thetas), dim), np.nan)
            for row, theta in enumerate(self._thetas):
                if theta is not None:
                    out[row] = theta
            self._cache["thetas"] = _frozen(out)
        return self._cache["thetas"]

    @property
    def descriptors(self) -> NDArray[np.float64]:
        """(n, d) behavioral descriptors."""
        if "descriptors" not in self._cache:
            dim = self._descriptor_dim or 0
            out = np.array(self._descriptors, dtype=np.float64).reshape(len(self._descriptors), dim)
            self._cache["descriptors"] = _frozen(out)
        return self._cache["descriptors"]

    @property
    def has_theta(self) -> NDArray[np.bool_]:
        """(n,) whether each policy's theta is known."""
        if "has_theta" not in self._cache:
            out = np.array([t is not None for t in self._thetas], dtype=bool)
            self._cache["has_theta"] = _frozen(out)
        return self._cache["has_theta"]

    @property
    def policy_ids(self) -> tuple[str, ...]:
        """The n policy ids, by index."""
        return tuple(self._ids)

    @property
    def constraints(self) -> NDArray[np.int64]:
        """(m, 2) rows (winner, loser)."""
        if "constraints" not in self._cache:
            out = np.array(self._pairs, dtype=np.int64).reshape(len(self._pairs), 2)
            self._cache["constraints"] = _frozen(out)
        return self._cache["constraints"]

    @property
    def weights(self) -> NDArray[np.float64]:
        """(m,) constraint weights in (0, 1]."""
        if "weights" not in self._cache:
            self._cache["weights"] = _frozen(np.array(self._weights, dtype=np.float64))
        return self._cache["weights"]

    @property
    def constraint_teachers(self) -> tuple[str, ...]:
        """The m teacher ids, by constraint."""
        return tuple(self._teachers)

    @property
    def ties(self) -> NDArray[np.int64]:
        """(k, 2) tied policy pairs."""
        if "ties" not in self._cache:
            out = np.array(self._tie_pairs, dtype=np.int64).reshape(len(self._tie_pairs), 2)
            self._cache["ties"] = _frozen(out)
        return self._cache["ties"]

    @property
    def tie_weights(self) -> NDArray[np.float64]:
        """(k,) tie weights in (0, 1]."""
        if "tie_weights" not in self._cache:
            self._cache["tie_weights"] = _frozen(np.array(self._tie_weights, dtype=np.float64))
        return self._cache["tie_weights"]

    @property
    def tie_teachers(self) -> tuple[str, ...]:
        """The k teacher ids, by tie."""
        return tuple(self._tie_teachers)

    def index_of(self, policy_id: str) -> int:
        """Index of the policy named ``policy_id``."""
        try:
            return self._index_of[policy_id]
        except KeyError:
            raise ValueError(
                f"policy_id must name a stored policy, got {policy_id!r} ({len(self)} stored)"
            ) from None

    # ------------------------------------------------------------------------ serialisation

    def to_arrays(self) -> dict[str, NDArray[Any]]:
        """All contents as plain numpy arrays (no object dtype), e.g. for ``np.savez``.

        Keys: ``thetas`` (n, D), ``descriptors`` (n, d), ``has_theta`` (n,), ``policy_ids`` (n,)
        str, ``constraints`` (m, 2), ``weights`` (m,), ``constraint_teachers`` (m,) str,
        ``ties`` (k, 2), ``tie_weights`` (k,), ``tie_teachers`` (k,) str, and 0-d int64
        ``best``, ``theta_dim``, ``descriptor_dim`` (-1 for None).
        """
        return {
            "thetas": self.thetas.copy(),
            "descriptors": self.descriptors.copy(),
            "has_theta": self.has_theta.copy(),
            "policy_ids": np.array(self._ids, dtype=np.str_),
            "constraints": self.constraints.copy(),
            "weights": self.weights.copy(),
            "constraint_teachers": np.array(self._teachers, dtype=np.str_),
            "ties": self.ties.copy(),
            "tie_weights": self.tie_weights.copy(),
            "tie_teachers": np.array(self._tie_teachers, dtype=np.str_),
            "best": np.array(-1 if self._best is None else self._best, dtype=np.int64),
            "theta_dim": np.array(-1 if self._theta_dim is None else self._theta_dim, np.int64),
            "descriptor_dim": np.array(
                -1 if self._descriptor_dim is None else self._descriptor_dim, np.int64
            ),
        }

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, ArrayLike]) -> Archive:
        """Rebuild an archive from :meth:`to_arrays` output, validating everything again."""
        missing = [k for k in _ARRAY_KEYS if k not in arrays]
        if missing:
            raise ValueError(f"arrays must have keys {list(_ARRAY_KEYS)}, missing {missing}")

        def scalar(name: str) -> int | None:
            value = int(np.asarray(arrays[name]).reshape(()))
            return None if value == -1 else value

        archive = cls(theta_dim=scalar("theta_dim"), descriptor_dim=scalar("descriptor_dim"))
        thetas = np.asarray(arrays["thetas"], dtype=np.float64)
        descriptors = np.asarray(arrays["descriptors"], dtype=np.float64)
        has_theta = np.asarray(arrays["has_theta"], dtype=bool).reshape(-1)
        ids = [str(s) for s in np.asarray(arrays["policy_ids"]).reshape(-1)]
        n = descriptors.shape[0] if descriptors.ndim == 2 else -1
        if descriptors.ndim != 2 or thetas.ndim != 2 or thetas.shape[0] != n:
            raise ValueError(
                f"thetas and descriptors must be 2-d with the same number of rows, got "
                f"{thetas.shape} and {descriptors.shape}"
            )
        if has_theta.shape != (n,) or len(ids) != n:
            raise ValueError(
                f"has_theta and policy_ids must have {n} entries, got {has_theta.shape[0]} and "
                f"{len(ids)}"
            )
        for row in range(n):
            theta = thetas[row] if has_theta[row] else None
            archive.add_policy(theta, descriptors[row], policy_id=ids[row])

        def table(pairs: str, weights: str, teachers: str) -> list[tuple[int, int, str, float]]:
            p = np.asarray(arrays[pairs])
            w = np.asarray(arrays[weights], dtype=np.float64).reshape(-1)
            t = [str(s) for s in np.asarray(arrays[teachers]).reshape(-1)]
            if p.size == 0:
                p = p.reshape(0, 2)
            if p.ndim != 2 or p.shape[1] != 2 or not (p.shape[0] == w.shape[0] == len(t)):
                raise ValueError(
                    f"{pairs}, {weights} and {teachers} must have shapes (m, 2), (m,), (m,), got "
                    f"{p.shape}, {w.shape}, ({len(t)},)"
                )
            if p.shape[0] and not np.issubdtype(p.dtype, np.integer):
                raise ValueError(f"{pairs} must hold integer indices, got dtype {p.dtype}")
            return [(int(a), int(b), tt, float(ww)) for (a, b), ww, tt in zip(p, w, t, strict=True)]

        for a, b, teacher, weight in table("constraints", "weights", "constraint_teachers"):
            archive.add_constraint(a, b, teacher=teacher, weight=weight, update_best=False)
        for a, b, teacher, weight in table("ties", "tie_weights", "tie_teachers"):
            archive.add_tie(a, b, teacher=teacher, weight=weight)
        archive.set_best(scalar("best"))
        return archive

    # ------------------------------------------------------------------------------ helpers

    def _check_index(self, index: int, name: str) -> int:
        if isinstance(index, bool | np.bool_):
            raise ValueError(f"{name} must be a policy index, got {index!r}")
        try:
            i = operator.index(index)
        except TypeError:
            raise ValueError(f"{name} must be an integer policy index, got {index!r}") from None
        n = len(self._descriptors)
        if not 0 <= i < n:
            raise ValueError(f"{name} must be a policy index in [0, {n}), got {i}")
        return i
