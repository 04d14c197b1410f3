"""The ideal infoGap of BIO-IRL: a volume ratio of the two BEC cones (seed 2).

Seed 2 (Niekum), BIO-IRL slides: infoGap compares the "N-demo remaining volume" (red: the cone
``BEC(D | pi_w)`` of the shown demonstrations) with the "N-optimal remaining volume" (blue: the cone
``BEC(D*_N | pi_w)`` of SCOT's ``N`` demonstrations under ``w``); "Intersection of volumes";
"Ideally: purple / (red + blue)"; "Approx: greedy hyperplane matching + angular distance" (the
approximation is :func:`swarm.safety.bio_irl.matching_gap`). This module computes the ideal one.

Cones. A cone is given by its facets, ``(m, k)`` normals: ``C = {w : rows @ w >= 0}`` (no rows:
all of ``R^k``). ``A`` is the demonstrations' cone, ``B`` the teaching set's.

Volume. The measure of a cone is the share of directions in it: ``vol(C) = sigma(C ∩ S^{k-1})``,
``sigma`` the uniform (rotation-invariant) probability on the unit sphere (``measure="sphere"``,
the default). Alternatively ``measure="l1"``: the share of the L1 sphere's uniform measure, i.e.
the prior mass of the cone under BIRL's prior (``w`` uniform on ``|w|_1 = 1``); as a density on
the unit sphere it is ``f(u) = |S^{k-1}| 2^{-k} (k - 1)! |u|_1^{-k}`` (the direction of i.i.d.
Laplace coordinates).

Overlap and gap (``kind``), with ``I = vol(A ∩ B)``, ``U = vol(A ∪ B) = vol(A) + vol(B) - I``:

- ``"jaccard"`` (default): ``gap = 1 - I / U``, one minus the share of the union the two cones
  agree on;
- ``"dice"``: ``gap = 1 - 2 I / (vol(A) + vol(B))``; ``I / (vol(A) + vol(B))`` is the slide's
  "purple / (red + blue)" read literally (red and blue the whole cones), in ``[0, 1/2]``.

Both are 0 exactly when the cones are equal (up to a null set) and 1 when they share no volume,
and both are decreasing functions of ``J = I / U`` (``2 I / (A + B) = 2 J / (1 + J)``), so they
order candidate rewards the same way; so does the other literal reading, purple over the red-only
and blue-only parts, ``I / (U - I) = J / (1 - J)``.

Estimator (:func:`cone_volumes`, ``method="is"``):

1. exact cases first. ``A = B`` (each cone's rows are non-negative combinations of the other's:
   Farkas, ``scipy.optimize.nnls`` residual ``<= tol``, as SCOT's redundancy test): gap 0, no
   sampling. ``A ∩ B`` without interior (the largest ``t`` with ``rows @ x >= t``,
   ``|x|_inf <= 1``, a linear program, is ``<= tol``): gap 1 (with both ``A`` and ``B`` without
   interior, and not equal, the ratio is ``0 / 0``: ``ValueError``; equal cones are gap 0 even
   without interior);
2. ``measure="sphere"``: every direction orthogonal to all rows of both cones is a lineality
   direction of both (one-hot features make ``(1, ..., 1)`` one), and for the rotation-invariant
   measure ``vol(C' x L) = vol(C')``, so the rows are expressed in an orthonormal basis of their
   span (dimension ``r <= k``) and the sphere is ``S^{r-1}``; ``"l1"`` is not rotation-invariant
   and stays in ``R^k``;
3. a pilot: hit-and-run, uniform in each cone cut to the unit ball (``n_pilot`` parallel chains
   of ``pilot_steps`` steps from an interior point; the directions of uniform points of
   ``C ∩ ball`` are uniform on ``C ∩ S``), for ``A``, ``B`` and, when neither contains the
   other, ``A ∩ B``; each cone's second moment ``M_C`` of the pilot directions shapes an angular
   central Gaussian ``ACG(M_C)`` (``u = z / |z|``, ``z ~ N(0, M_C)``, density
   ``det(M_C)^{-1/2} (u^T M_C^{-1} u)^{-r/2}`` w.r.t. ``sigma``), folded onto the half-sphere of
   the pilot's mean direction when every pilot direction lies in it (density doubled there);
4. importance sampling from the defensive mixture ``q = eps sigma + (1 - eps) mean_C ACG_C``,
   ``eps = 0.1`` (:data:`DEFENSIVE`): ``n_samples`` i.i.d. directions, weights ``f / q`` (``f = 1``
   for the sphere) bounded by ``max f / eps``, so every estimate below is unbiased (the ratios
   consistent) with a finite variance, whatever the pilot found: the pilot changes only the
   variance;
5. ``vol(C) = mean(weight 1_C)``, and the overlap as a ratio estimator
   ``J = sum(weight 1_{A∩B}) / sum(weight 1_{A∪B})`` with its delta-method standard error
   ``sqrt(sum(weight^2 (1_{A∩B} - J 1_{A∪B})^2)) / sum(weight 1_{A∪B})``, the same for Dice
   (consistent, with a bias of order ``1 / n_samples``). When no draw falls in ``A ∩ B`` (or
   every draw of the union does), that standard error is 0 and says nothing: the intersection's
   volume is then below the estimator's resolution.

``method="plain"``: plain Monte Carlo, ``n_samples`` draws from the measure itself (uniform on the
sphere, or the L1 sphere's uniform), the same ratio estimators; a baseline whose hit rate in the
small cones of the BIO-IRL tasks is low (``docs/bio_irl.md``).

:func:`exact_volumes_2d`: in the plane the cones are arcs, and the exact lengths give a reference.

:class:`VolumeTeachingModel`: a :class:`swarm.safety.bio_irl.TeachingModel` whose infoGap is the
volume gap (so :class:`swarm.safety.bio_irl.BIOIRL` runs with it when given it as ``teaching``).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog, nnls

from scenarios.mdps.feature_grid import FeatureGrid
from swarm.checks import check_number
from swarm.safety._checks import check_int, check_rng
from swarm.safety.bio_irl import TeachingModel, _check_trajectories, _pairs_of

__all__ = [
    "KINDS",
    "MEASURES",
    "METHODS",
    "ConeVolumes",
    "VolumeTeachingModel",
    "cone_volumes",
    "exact_volumes_2d",
    "gap_from_volumes",
    "volume_gap",
]

KINDS = ("jaccard", "dice")
"""Gap definitions (module docstring)."""
MEASURES = ("sphere", "l1")
"""Measures of directions (module docstring)."""
METHODS = ("is", "plain")
"""Estimators: importance sampling with a hit-and-run pilot, or plain Monte Carlo."""

DEFENSIVE = 0.1
"""Weight ``eps`` of the measure itself in the importance proposal (bounds the weights)."""
_RANK_TOL = 1e-10  # relative singular value below which a direction is outside the rows' span


@dataclass(frozen=True)
class ConeVolumes:
    """Measures of the two cones and their gap (module docstring).

    Attributes:
        demo: ``vol(A)``, the demonstrations' cone, a share of the measure in ``[0, 1]``.
        teach: ``vol(B)``, the teaching set's cone.
        inter: ``vol(A ∩ B)``.
        union: ``vol(A ∪ B)``.
        gap: the gap of ``kind``, in ``[0, 1]``.
        se: standard error of ``gap`` (0 when ``exact``).
        demo_se: standard error of ``demo`` (0 when not sampled).
        teach_se: standard error of ``teach``.
        kind: ``"jaccard"`` or ``"dice"``.
        measure: ``"sphere"`` or ``"l1"``.
        method: ``"is"``, ``"plain"``, or ``"exact"`` (decided without sampling: equal cones, or
            an intersection without interior; the volumes are then NaN unless known).
        n_samples: directions drawn (0 when exact).
        dim: dimension of the space sampled in (``r`` for the sphere, ``k`` for L1).
        hits: draws that fell in ``A ∪ B``.
        ess: effective sample size ``(sum w)^2 / sum w^2`` of the weights of those hits.
    """

    demo: float
    teach: float
    inter: float
    union: float
    gap: float
    se: float
    demo_se: float
    teach_se: float
    kind: str
    measure: str
    method: str
    n_samples: int
    dim: int
    hits: int
    ess: float


def _check_facets(rows: object, name: str, k: int | None = None) -> np.ndarray:
    """``(m, k)`` finite rows with non-zero norms, scaled to unit length."""
    arr = np.asarray(rows, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 1 or (k is not None and arr.shape[1] != k):
        want = "(m, k) with k >= 1" if k is None else f"(m, {k})"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {int(np.sum(~np.isfinite(arr)))} non-finite")
    norms = np.linalg.norm(arr, axis=1)
    if arr.shape[0] and norms.min() <= 1e-12:
        raise ValueError(
            f"{name} must have non-zero rows (a facet normal), got a row of norm {norms.min():.3g}"
        )
    return arr / norms[:, None] if arr.shape[0] else arr


def _check_choice(name: str, value: object, options: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name} must be one of {options}, got {value!r}")
    return value


def gap_from_volumes(demo: float, teach: float, inter: float, kind: str = "jaccard") -> float:
    """The gap of ``kind`` from the three volumes ``vol(A)``, ``vol(B)``, ``vol(A ∩ B)``.

    Raises:
        ValueError: an unknown ``kind``, volumes that are not consistent (negative, ``inter``
            above either cone) or ``vol(A) = vol(B) = 0`` (the ratio is ``0 / 0``).
    """
    kind = _check_choice("kind", kind, KINDS)
    vals = [check_number(n, v, strict=False) for n, v in (("demo", demo), ("teach", teach))]
    i = check_number("inter", inter, strict=False)
    a, b = vals
    if i > min(a, b) * (1 + 1e-12) + 1e-300:
        raise ValueError(f"inter must be <= demo and teach, got {i} > min({a}, {b})")
    if a + b == 0.0:
        raise ValueError("both cones have volume 0: the gap is 0 / 0")
    overlap = i / (a + b - i) if kind == "jaccard" else 2.0 * i / (a + b)
    return float(min(1.0, max(0.0, 1.0 - overlap)))


def _contains(outer: np.ndarray, inner: np.ndarray, tol: float) -> bool:
    """Whether the cone of ``inner``'s rows lies in the cone of ``outer``'s rows: every outer row
    is a non-negative combination of inner rows (Farkas), to an NNLS residual of ``tol``."""
    if outer.shape[0] == 0:
        return True
    if inner.shape[0] == 0:
        return False
    return all(nnls(inner.T, row)[1] <= tol for row in outer)


def _interior_point(rows: np.ndarray) -> tuple[np.ndarray, float]:
    """``(x, t)``: ``max t`` s.t. ``rows @ x >= t``, ``|x|_inf <= 1``, ``t <= 1`` (unit rows:
    ``t`` is the radius of a ball around ``x`` inside the cone)."""
    k = rows.shape[1]
    if rows.shape[0] == 0:
        x = np.zeros(k)
        x[0] = 1.0
        return x, 1.0
    res = linprog(
        np.r_[np.zeros(k), -1.0],
        A_ub=np.c_[-rows, np.ones(rows.shape[0])],
        b_ub=np.zeros(rows.shape[0]),
        bounds=[(-1.0, 1.0)] * k + [(None, 1.0)],
        method="highs",
    )
    if res.status != 0:
        raise ValueError(f"the interior-point LP failed: {res.message}")
    return res.x[:k], float(-res.fun)


def _hit_and_run(
    rows: np.ndarray, x0: np.ndarray, n_chains: int, n_steps: int, rng: np.random.Generator
) -> np.ndarray:
    """``(n_chains, r)`` points of ``n_chains`` parallel hit-and-run chains (``n_steps`` each,
    from ``x0``, inside the cone) whose target is uniform on ``{rows @ x >= 0, |x| <= 1}``."""
    r = x0.size
    x = np.tile(x0, (n_chains, 1))
    for _ in range(n_steps):
        d = rng.standard_normal((n_chains, r))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        xd = np.einsum("ij,ij->i", x, d)
        root = np.sqrt(np.maximum(xd**2 - np.einsum("ij,ij->i", x, x) + 1.0, 0.0))
        lo, hi = -xd - root, -xd + root  # the ball
        if rows.shape[0]:
            ax, ad = x @ rows.T, d @ rows.T  # (n, m); ax >= 0 inside
            with np.errstate(divide="ignore", invalid="ignore"):
                s = -ax / ad
            lo = np.maximum(lo, np.where(ad > 0, s, -np.inf).max(axis=1))
            hi = np.minimum(hi, np.where(ad < 0, s, np.inf).min(axis=1))
        hi = np.maximum(hi, lo)
        x = x + (lo + (hi - lo) * rng.random(n_chains))[:, None] * d
    return x


def _l1_density(u: np.ndarray) -> np.ndarray:
    """The L1 sphere's uniform measure as a density w.r.t. ``sigma`` on ``S^{k-1}``."""
    k = u.shape[1]
    log_c = (
        math.log(2.0)
        + (k / 2) * math.log(math.pi)
        - math.lgamma(k / 2)  # |S^{k-1}|
        - k * math.log(2.0)
        + math.lgamma(k)
    )
    return np.exp(log_c - k * np.log(np.abs(u).sum(axis=1)))


class _ACG:
    """Angular central Gaussian on ``S^{r-1}``: ``u = z / |z|``, ``z ~ N(0, cov)``; folded onto
    the half-sphere ``center . u > 0`` when ``center`` is given (density doubled there, 0 on the
    other side)."""

    def __init__(self, cov: np.ndarray, center: np.ndarray | None = None) -> None:
        r = cov.shape[0]
        vals, vecs = np.linalg.eigh(cov)
        vals = np.maximum(vals, 1e-12 * vals.max())
        self.sqrt = vecs * np.sqrt(vals)
        self.prec = (vecs / vals) @ vecs.T
        self.log_norm = -0.5 * float(np.log(vals).sum())
        self.r = r
        self.center = center

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        z = rng.standard_normal((n, self.r)) @ self.sqrt.T
        u = z / np.linalg.norm(z, axis=1, keepdims=True)
        if self.center is not None:
            u *= np.where(u @ self.center < 0, -1.0, 1.0)[:, None]
        return u

    def density(self, u: np.ndarray) -> np.ndarray:
        quad = np.einsum("ij,jk,ik->i", u, self.prec, u)
        d = np.exp(self.log_norm - 0.5 * self.r * np.log(quad))
        if self.center is not None:
            d = np.where(u @ self.center > 0, 2.0 * d, 0.0)
        return d


def _fit_component(
    rows: np.ndarray, n_pilot: int, pilot_steps: int, rng: np.random.Generator
) -> _ACG:
    """An ACG proposal shaped by hit-and-run directions uniform in the cone of ``rows``."""
    x0, _ = _interior_point(rows)
    x0 = 0.5 * x0 / np.linalg.norm(x0)
    pts = _hit_and_run(rows, x0, n_pilot, pilot_steps, rng)
    dirs = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    m = dirs.mean(axis=0)
    m /= np.linalg.norm(m)
    # a cone inside a half-sphere: fold the (antipodally symmetric) ACG onto it
    return _ACG(dirs.T @ dirs / dirs.shape[0], m if np.all(dirs @ m > 0) else None)


def _uniform_sphere(n: int, r: int, rng: np.random.Generator) -> np.ndarray:
    z = rng.standard_normal((n, r))
    return z / np.linalg.norm(z, axis=1, keepdims=True)


def _exact(kind: str, measure: str, dim: int, gap: float, vols: tuple[float, ...]) -> ConeVolumes:
    nan = math.nan
    a, b, i, u = vols if vols else (nan, nan, nan, nan)
    return ConeVolumes(a, b, i, u, gap, 0.0, 0.0, 0.0, kind, measure, "exact", 0, dim, 0, nan)


def cone_volumes(
    demo_facets: np.ndarray,
    teach_facets: np.ndarray,
    *,
    n_samples: int,
    rng: np.random.Generator,
    kind: str = "jaccard",
    measure: str = "sphere",
    method: str = "is",
    n_pilot: int = 256,
    pilot_steps: int = 30,
    tol: float = 1e-7,
) -> ConeVolumes:
    """Estimate the volumes of the demonstrations' and the teaching set's cones and their gap.

    Args:
        demo_facets: ``(m_A, k)`` normals of ``A = BEC(D | pi_w)`` (non-zero rows, any length;
            no rows: all of ``R^k``).
        teach_facets: ``(m_B, k)`` normals of ``B = BEC(D*_N | pi_w)``.
        n_samples: directions drawn, >= 2.
        rng: the only source of randomness.
        kind: ``"jaccard"`` (``1 - I / U``) or ``"dice"`` (``1 - 2 I / (vol A + vol B)``).
        measure: ``"sphere"`` (uniform on the unit sphere) or ``"l1"`` (uniform on the L1
            sphere, BIRL's prior).
        method: ``"is"`` (importance sampling, module docstring) or ``"plain"`` Monte Carlo.
        n_pilot: hit-and-run chains per cone for the proposal (``"is"``), >= 2.
        pilot_steps: steps per pilot chain, >= 1.
        tol: tolerance of the exact cases (NNLS residual, interior radius), > 0.

    Returns:
        The :class:`ConeVolumes`.

    Raises:
        ValueError: bad shapes, non-finite or zero rows, different ``k``, an unknown ``kind``,
            ``measure`` or ``method``, bad counts, ``rng`` not a ``numpy.random.Generator``, or
            both cones without interior.
    """
    a = _check_facets(demo_facets, "demo_facets")
    b = _check_facets(teach_facets, "teach_facets", a.shape[1])
    n = check_int("n_samples", n_samples, 2)
    check_rng(rng)
    kind = _check_choice("kind", kind, KINDS)
    measure = _check_choice("measure", measure, MEASURES)
    method = _check_choice("method", method, METHODS)
    n_pilot = check_int("n_pilot", n_pilot, 2)
    pilot_steps = check_int("pilot_steps", pilot_steps, 1)
    tol = check_number("tol", tol)

    both = np.concatenate([a, b])
    if measure == "sphere":
        if both.shape[0] == 0:
            return _exact(kind, measure, 0, 0.0, (1.0, 1.0, 1.0, 1.0))
        _, sv, vt = np.linalg.svd(both, full_matrices=False)
        basis = vt[sv > _RANK_TOL * sv[0]].T  # (k, r)
        a, b = a @ basis, b @ basis
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        b /= np.linalg.norm(b, axis=1, keepdims=True)
        both = np.concatenate([a, b])
    dim = a.shape[1]
    if _contains(a, b, tol) and _contains(b, a, tol):
        return _exact(kind, measure, dim, 0.0, ())
    if _interior_point(both)[1] <= tol:
        ta, tb = _interior_point(a)[1], _interior_point(b)[1]
        if ta <= tol and tb <= tol:
            raise ValueError(
                "both cones have no interior (interior radius <= tol): the volume gap is 0 / 0"
            )
        return _exact(kind, measure, dim, 1.0, ())

    if method == "plain":
        if measure == "sphere":
            u = _uniform_sphere(n, dim, rng)
        else:
            u = rng.laplace(size=(n, dim))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
        weights = np.ones(n)
    else:
        cones = [a, b]
        if not (_contains(a, b, tol) or _contains(b, a, tol)):
            cones.append(both)  # the intersection, when it is neither cone
        comps = [_fit_component(rows, n_pilot, pilot_steps, rng) for rows in cones]
        n_comp = len(comps)
        which = rng.choice(n_comp + 1, size=n, p=[DEFENSIVE] + [(1 - DEFENSIVE) / n_comp] * n_comp)
        counts = np.bincount(which, minlength=n_comp + 1)
        u = np.concatenate(
            [_uniform_sphere(int(counts[0]), dim, rng)]
            + [c.sample(int(m), rng) for c, m in zip(comps, counts[1:], strict=True)]
        )
        q = DEFENSIVE + (1 - DEFENSIVE) * np.mean([c.density(u) for c in comps], axis=0)
        f = np.ones(n) if measure == "sphere" else _l1_density(u)
        weights = f / q

    in_a = (u @ a.T >= 0).all(axis=1)
    in_b = (u @ b.T >= 0).all(axis=1)
    in_i, in_u = in_a & in_b, in_a | in_b
    wa, wb, wi, wu = (weights * m for m in (in_a, in_b, in_i, in_u))
    vol = [float(x.mean()) for x in (wa, wb, wi, wu)]
    hits = int(in_u.sum())
    ess = float(wu.sum() ** 2 / np.sum(wu**2)) if hits else 0.0
    if kind == "jaccard":
        num, den = wi, wu
    else:
        num, den = 2.0 * wi, wa + wb
    if den.sum() == 0.0:
        raise ValueError(
            f"no draw of {n} fell in either cone: the volumes are below the estimator's "
            "resolution; expected more n_samples"
        )
    ratio = float(num.sum() / den.sum())
    se = float(np.sqrt(np.sum((num - ratio * den) ** 2)) / den.sum())
    return ConeVolumes(
        vol[0],
        vol[1],
        vol[2],
        vol[3],
        min(1.0, max(0.0, 1.0 - ratio)),
        se,
        float(wa.std(ddof=1) / math.sqrt(n)),
        float(wb.std(ddof=1) / math.sqrt(n)),
        kind,
        measure,
        method,
        n,
        dim,
        hits,
        ess,
    )


def volume_gap(
    demo_facets: np.ndarray,
    teach_facets: np.ndarray,
    *,
    n_samples: int,
    rng: np.random.Generator,
    kind: str = "jaccard",
    measure: str = "sphere",
    method: str = "is",
    tol: float = 1e-7,
) -> float:
    """The volume gap in ``[0, 1]`` (:func:`cone_volumes`'s ``gap``; arguments as there)."""
    return cone_volumes(
        demo_facets,
        teach_facets,
        n_samples=n_samples,
        rng=rng,
        kind=kind,
        measure=measure,
        method=method,
        tol=tol,
    ).gap


def exact_volumes_2d(
    demo_facets: np.ndarray, teach_facets: np.ndarray, kind: str = "jaccard"
) -> tuple[float, float, float, float, float]:
    """Exact ``(vol A, vol B, vol A∩B, vol A∪B, gap)`` in the plane (uniform on the circle).

    Each half-plane ``n . x >= 0`` is the half circle of angles within ``pi / 2`` of ``n``'s; the
    cones' membership is constant between the arcs' end points, so the lengths of the pieces
    between sorted end points, tested at their midpoints, add up exactly.

    Args:
        demo_facets: ``(m_A, 2)`` non-zero normals.
        teach_facets: ``(m_B, 2)`` non-zero normals.
        kind: ``"jaccard"`` or ``"dice"``.

    Raises:
        ValueError: not ``(m, 2)``, non-finite or zero rows, an unknown ``kind``, or both cones of
            length 0.
    """
    a = _check_facets(demo_facets, "demo_facets", 2)
    b = _check_facets(teach_facets, "teach_facets", 2)
    kind = _check_choice("kind", kind, KINDS)
    phi = np.arctan2(np.r_[a[:, 1], b[:, 1]], np.r_[a[:, 0], b[:, 0]])
    ends = np.sort(np.mod(np.r_[phi - math.pi / 2, phi + math.pi / 2, 0.0], 2 * math.pi))
    ends = np.r_[ends, ends[0] + 2 * math.pi]
    lengths = np.diff(ends)
    mid = ends[:-1] + lengths / 2
    pts = np.stack([np.cos(mid), np.sin(mid)], axis=1)
    in_a = (pts @ a.T >= 0).all(axis=1)
    in_b = (pts @ b.T >= 0).all(axis=1)
    tot = 2 * math.pi
    va, vb = float(lengths[in_a].sum() / tot), float(lengths[in_b].sum() / tot)
    vi, vu = float(lengths[in_a & in_b].sum() / tot), float(lengths[in_a | in_b].sum() / tot)
    return va, vb, vi, vu, gap_from_volumes(va, vb, vi, kind)


class VolumeTeachingModel(TeachingModel):
    """A :class:`swarm.safety.bio_irl.TeachingModel` whose infoGap is the volume gap.

    The same SCOT teacher and the same facets (cached per policy); :meth:`info_gap` (and what
    :class:`swarm.safety.bio_irl.BIOIRL` calls when given this model as ``teaching``) returns
    :func:`volume_gap` of the demonstrations' and the teaching set's facets instead of the greedy
    matching gap. The estimate's generator is seeded from ``seed``, the policy and the
    demonstrated pairs, so the gap is a function of ``(pi_w, D)``: an MCMC chain sees one value
    per policy, and two runs see the same values.

    Args:
        grid, horizon, starts, tol: as :class:`swarm.safety.bio_irl.TeachingModel`.
        n_samples: directions per estimate, >= 2.
        seed: base seed of the estimates, an int >= 0.
        kind: ``"jaccard"`` or ``"dice"``.
        measure: ``"sphere"`` or ``"l1"``.
    """

    def __init__(
        self,
        grid: FeatureGrid,
        horizon: int,
        starts: np.ndarray | None = None,
        tol: float = 1e-7,
        *,
        n_samples: int = 2000,
        seed: int = 0,
        kind: str = "jaccard",
        measure: str = "sphere",
    ) -> None:
        super().__init__(grid, horizon, starts, tol)
        self.n_samples = check_int("n_samples", n_samples, 2)
        self.seed = check_int("seed", seed, 0)
        self.kind = _check_choice("kind", kind, KINDS)
        self.measure = _check_choice("measure", measure, MEASURES)
        self.n_estimates = 0

    def volumes(self, policy: np.ndarray, trajectories: Sequence[tuple]) -> ConeVolumes:
        """:func:`cone_volumes` of ``BEC(D | pi)`` and ``BEC(D*_N | pi)``, ``N = len(D)``."""
        trajs = _check_trajectories(trajectories, self.grid.n_states, self.grid.n_actions)
        return self._volumes(self._policy(policy), trajs, _pairs_of(trajs))

    def _volumes(self, pi: np.ndarray, trajs: list, pairs: np.ndarray) -> ConeVolumes:
        a = self._normals(self._entry(pi)[0], pairs)
        b = self.teaching_normals(pi, len(trajs))
        rng = np.random.default_rng(
            [self.seed, zlib.crc32(pi.tobytes()), zlib.crc32(np.ascontiguousarray(pairs).tobytes())]
        )
        self.n_estimates += 1
        return cone_volumes(
            a,
            b,
            n_samples=self.n_samples,
            rng=rng,
            kind=self.kind,
            measure=self.measure,
            tol=self.tol,
        )

    def _gap(self, pi: np.ndarray, trajs: list, pairs: np.ndarray) -> float:
        return self._volumes(pi, trajs, pairs).gap
