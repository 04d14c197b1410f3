from __future__ import annotations

import math
import re

import numpy as np
import pytest

from scenarios.mdps.feature_grid import FeatureGrid, FeatureGridConfig
from swarm.safety.bio_irl import BIOIRL, TeachingModel
from swarm.safety.bio_volume import (
    ConeVolumes,
    VolumeTeachingModel,
    _hit_and_run,
    cone_volumes,
    exact_volumes_2d,
    gap_from_volumes,
    volume_gap,
)
from teachers.machine_teaching import candidate_demos, scot


def unit(deg: float) -> np.ndarray:
    r = math.radians(deg)
    return np.array([math.cos(r), math.sin(r)])


def rows(*degs: float) -> np.ndarray:
    return np.array([unit(d) for d in degs]).reshape(-1, 2)


# A = angles within 90 of 0 and of 50: [-40, 90], 130 degrees; B = within 90 of 40 and of 100:
# [10, 130], 120 degrees; A ∩ B = [10, 90], 80; A ∪ B = [-40, 130], 170
A2, B2 = rows(0, 50), rows(40, 100)
EXACT2 = (130 / 360, 120 / 360, 80 / 360, 170 / 360)


def test_exact_2d_volumes_by_hand():
    va, vb, vi, vu, gap = exact_volumes_2d(A2, B2)
    assert (va, vb, vi, vu) == pytest.approx(EXACT2, abs=1e-14)
    assert gap == pytest.approx(1 - 80 / 170, abs=1e-14)
    assert exact_volumes_2d(A2, B2, "dice")[4] == pytest.approx(1 - 160 / 250, abs=1e-14)
    # no rows: the whole circle; one row: a half circle inside it
    assert exact_volumes_2d(np.zeros((0, 2)), rows(90)) == pytest.approx((1, 0.5, 0.5, 1, 0.5))
    # arcs that only touch ([0, 90] and [90, 180]): no common length, gap 1
    assert exact_volumes_2d(rows(0, 90), rows(90, 180))[2:] == pytest.approx((0, 0.5, 1))
    # the same cone from other rows (a redundant row added, order changed): gap 0
    assert exact_volumes_2d(A2, rows(25, 50, 0))[4] == pytest.approx(0.0, abs=1e-14)
    # a cone that is a line (rows n and -n) has length 0
    assert exact_volumes_2d(rows(0, 180, 90), rows(0))[0] == 0.0


def test_gap_from_volumes_by_hand():
    assert gap_from_volumes(0.3, 0.2, 0.1) == pytest.approx(1 - 0.1 / 0.4)
    assert gap_from_volumes(0.3, 0.2, 0.1, "dice") == pytest.approx(1 - 0.2 / 0.5)
    assert gap_from_volumes(0.3, 0.0, 0.0) == 1.0
    assert gap_from_volumes(0.25, 0.25, 0.25) == 0.0


@pytest.mark.parametrize("method", ["is", "plain"])
@pytest.mark.parametrize("kind", ["jaccard", "dice"])
def test_estimator_matches_the_exact_arcs_within_5_se(method, kind):
    exact = exact_volumes_2d(A2, B2, kind)
    r = cone_volumes(A2, B2, n_samples=4000, rng=np.random.default_rng(1), kind=kind, method=method)
    assert r.method == method and r.dim == 2 and r.n_samples == 4000
    assert 0 < r.se < 0.02
    assert abs(r.gap - exact[4]) < 5 * r.se
    assert abs(r.demo - exact[0]) < 5 * r.demo_se
    assert abs(r.teach - exact[1]) < 5 * r.teach_se
    assert r.inter <= min(r.demo, r.teach) and r.union == pytest.approx(
        r.demo + r.teach - r.inter, abs=1e-12
    )


def test_standard_error_matches_the_spread_over_seeds():
    exact = exact_volumes_2d(A2, B2)[4]
    runs = [cone_volumes(A2, B2, n_samples=400, rng=np.random.default_rng(s)) for s in range(60)]
    gaps = np.array([r.gap for r in runs])
    ses = np.array([r.se for r in runs])
    # the sd of 60 estimates has a relative error of about 1 / sqrt(118) = 0.09
    assert 0.7 < gaps.std(ddof=1) / ses.mean() < 1.4
    assert abs(gaps.mean() - exact) < 5 * gaps.std(ddof=1) / math.sqrt(60)


def test_seeded_estimates_are_reproducible():
    r1 = cone_volumes(A2, B2, n_samples=500, rng=np.random.default_rng(7))
    r2 = cone_volumes(A2, B2, n_samples=500, rng=np.random.default_rng(7))
    r3 = cone_volumes(A2, B2, n_samples=500, rng=np.random.default_rng(8))
    assert r1 == r2
    assert r1.gap != r3.gap
    assert volume_gap(A2, B2, n_samples=500, rng=np.random.default_rng(7)) == r1.gap


def girard_fraction(normals: np.ndarray) -> float:
    """Share of the sphere in the simplicial cone of 3 unit normals: the spherical triangle's
    angles are pi - angle(n_i, n_j), its area their sum minus pi (Girard)."""
    dihedral = [
        math.pi - math.acos(float(normals[i] @ normals[j])) for i, j in ((0, 1), (0, 2), (1, 2))
    ]
    return (sum(dihedral) - math.pi) / (4 * math.pi)


def sphere_grid(n_z: int = 700, n_phi: int = 1400) -> np.ndarray:
    """Midpoints of an equal-area grid of the unit sphere (uniform in z and phi: Archimedes)."""
    z = -1 + (np.arange(n_z) + 0.5) * 2 / n_z
    phi = (np.arange(n_phi) + 0.5) * 2 * math.pi / n_phi
    zz, pp = np.meshgrid(z, phi, indexing="ij")
    s = np.sqrt(1 - zz**2)
    return np.stack([s * np.cos(pp), s * np.sin(pp), zz], axis=-1).reshape(-1, 3)


def normalized(m: np.ndarray) -> np.ndarray:
    m = np.asarray(m, dtype=float)
    return m / np.linalg.norm(m, axis=1, keepdims=True)


A3 = normalized([[1, 0, 0], [0, 1, 0], [1, 1, -1]])  # x, y >= 0, z <= x + y
B3 = normalized([[1, 0, -0.3], [0.5, 1, 0], [0.2, 0, 1]])  # overlaps A3, neither contains it


def test_3d_against_girard_and_a_brute_force_sphere_grid():
    assert girard_fraction(np.eye(3)) == pytest.approx(1 / 8)
    grid = sphere_grid()
    in_a = (grid @ A3.T >= 0).all(axis=1)
    in_b = (grid @ B3.T >= 0).all(axis=1)
    # the grid reference itself against Girard's exact areas (error well below the MC's)
    assert in_a.mean() == pytest.approx(girard_fraction(A3), abs=5e-4)
    assert in_b.mean() == pytest.approx(girard_fraction(B3), abs=5e-4)
    ref_gap = 1 - (in_a & in_b).mean() / (in_a | in_b).mean()
    assert 0.2 < ref_gap < 0.9  # a real partial overlap
    r = cone_volumes(A3, B3, n_samples=6000, rng=np.random.default_rng(3))
    assert abs(r.gap - ref_gap) < 5 * r.se + 1e-3
    assert abs(r.demo - girard_fraction(A3)) < 5 * r.demo_se
    assert abs(r.teach - girard_fraction(B3)) < 5 * r.teach_se
    # a nested pair: the orthant inside the quarter space x, y >= 0: I / U = (1/8) / (1/4)
    nested = cone_volumes(np.eye(3), np.eye(3)[:2], n_samples=4000, rng=np.random.default_rng(4))
    assert abs(nested.gap - 0.5) < 5 * nested.se


def test_common_lineality_drops_out_on_the_sphere():
    # rows orthogonal to (1, 1, 1), as one-hot features make them: the cones are cylinders over
    # 2-d cones, and their sphere measure is that of the 2-d arcs
    basis = np.array([[1, -1, 0], [1, 1, -2]]) / np.array([[math.sqrt(2)], [math.sqrt(6)]])
    a, b = A2 @ basis, B2 @ basis
    r = cone_volumes(a, b, n_samples=4000, rng=np.random.default_rng(5))
    assert r.dim == 2
    assert abs(r.gap - exact_volumes_2d(A2, B2)[4]) < 5 * r.se
    assert abs(r.demo - EXACT2[0]) < 5 * r.demo_se


def test_l1_measure_against_the_exact_diamond():
    # the uniform measure of the L1 circle is uniform length on the diamond |x| + |y| = 1;
    # A = angles [0, 30] lies on the first edge, from (1, 0) to (cos 30, sin 30) / (cos + sin)
    a = rows(90, -60)  # y >= 0, angles within 90 of -60
    b = rows(0, 90)  # the quadrant
    end = unit(30) / np.abs(unit(30)).sum()
    share_a = float(np.linalg.norm(end - [1.0, 0.0])) / (4 * math.sqrt(2))
    exact_l1 = 1 - share_a / 0.25  # A inside B: I / U = vol A / vol B
    assert exact_volumes_2d(a, b)[4] == pytest.approx(1 - 1 / 3)  # the sphere's is other
    for method in ("is", "plain"):
        r = cone_volumes(
            a, b, n_samples=20000, rng=np.random.default_rng(6), measure="l1", method=method
        )
        assert abs(r.gap - exact_l1) < 5 * r.se
        assert abs(r.demo - share_a) < 5 * r.demo_se
        if method == "is":
            assert abs(r.gap - (1 - 1 / 3)) > 3 * r.se  # and it tells the two measures apart


def test_hit_and_run_is_uniform_in_the_cone_and_ball():
    quadrant = np.eye(2)
    pts = _hit_and_run(quadrant, np.array([0.3, 0.3]), 4000, 20, np.random.default_rng(0))
    assert (pts >= 0).all() and (np.linalg.norm(pts, axis=1) <= 1 + 1e-12).all()
    ang = np.arctan2(pts[:, 1], pts[:, 0])  # uniform on [0, pi / 2]: sd (pi / 2) / sqrt 12
    assert abs(ang.mean() - math.pi / 4) < 5 * (math.pi / 2) / math.sqrt(12 * 4000)
    inner = np.linalg.norm(pts, axis=1) <= 0.5  # area share 1/4
    assert abs(inner.mean() - 0.25) < 5 * math.sqrt(0.25 * 0.75 / 4000)


def test_exact_cases_equal_cones_and_an_intersection_without_interior():
    same = cone_volumes(A2, rows(50, 25, 0), n_samples=100, rng=np.random.default_rng(0))
    assert (same.gap, same.se, same.method, same.n_samples) == (0.0, 0.0, "exact", 0)
    for kind in ("jaccard", "dice"):
        r = cone_volumes(A3, A3[::-1], n_samples=100, rng=np.random.default_rng(0), kind=kind)
        assert r.gap == 0.0
    assert (
        cone_volumes(
            np.zeros((0, 4)), np.zeros((0, 4)), n_samples=10, rng=np.random.default_rng(0)
        ).gap
        == 0.0
    )
    # x >= 0 and its opposite half-space x <= 0 meet in a plane only
    touch = cone_volumes(A3[:1], -A3[:1], n_samples=100, rng=np.random.default_rng(0))
    assert (touch.gap, touch.method) == (1.0, "exact")
    # a cone that is a plane (rows n, -n) against a proper one
    flat = np.concatenate([A3[:1], -A3[:1]])
    assert cone_volumes(flat, A3, n_samples=100, rng=np.random.default_rng(0)).gap == 1.0
    with pytest.raises(ValueError, match=re.escape("both cones have no interior")):
        cone_volumes(flat, flat[:, [1, 0, 2]], n_samples=100, rng=np.random.default_rng(0))


@pytest.fixture(scope="module")
def task() -> FeatureGrid:
    cfg = FeatureGridConfig(width=5, height=5, n_features=5, p_success=1.0)
    return FeatureGrid.random(cfg, np.random.default_rng(2))


def test_importance_sampling_agrees_with_plain_mc_on_a_real_bec_pair(task):
    tm = TeachingModel(task, horizon=3)
    pi = task.policy_iteration()[2]
    demos = candidate_demos(task, pi, 3, np.array([0, 12]))
    a, b = tm.demo_normals(pi, demos), tm.teaching_normals(pi, 2)
    r_is = cone_volumes(a, b, n_samples=20000, rng=np.random.default_rng(0))
    r_mc = cone_volumes(a, b, n_samples=20000, rng=np.random.default_rng(1), method="plain")
    assert r_is.dim == 4  # 5 one-hot features: (1, ..., 1) is a lineality direction
    assert 0.05 < r_is.gap < 0.999
    assert abs(r_is.gap - r_mc.gap) < 5 * math.hypot(r_is.se, r_mc.se)
    assert r_is.se < r_mc.se  # and the reason for it


def corridor() -> FeatureGrid:
    """3 x 1, phi = (1, 0), (0, 1), (1, 1), w = (1/2, 1/2), gamma 1/2 (as in test_safety_bio_irl)."""
    phi = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    return FeatureGrid(3, 1, phi, np.array([0.5, 0.5]), np.array([0]), 1.0, 0.5)


def test_volume_teaching_model_by_hand_on_the_corridor():
    # teaching facets (1, 0) and (-1, 2)/sqrt 5: angles [atan(1/2), 90], width atan 2; from state
    # 1 the facets (1, 0) and (1, 2)/sqrt 5: [-atan(1/2), 90], width pi - atan 2, which contains
    # the teaching cone: gap 1 - atan 2 / (pi - atan 2); from 2 only (1, 0), a half circle:
    # 1 - atan 2 / pi; from 0, the teaching set: 0
    g = corridor()
    pi = g.policy_iteration()[2]
    vm = VolumeTeachingModel(g, 3, n_samples=4000, seed=1)
    expected = {1: 1 - math.atan(2) / (math.pi - math.atan(2)), 2: 1 - math.atan(2) / math.pi}
    for start, gap in expected.items():
        demo = [g.rollout(pi, start, 3)]
        r = vm.volumes(pi, demo)
        assert isinstance(r, ConeVolumes) and r.method == "is"
        assert abs(r.gap - gap) < 5 * r.se
        assert vm.info_gap(pi, demo) == r.gap  # seeded by (seed, policy, pairs): the same value
        assert VolumeTeachingModel(g, 3, n_samples=4000, seed=1).info_gap(pi, demo) == r.gap
        assert VolumeTeachingModel(g, 3, n_samples=4000, seed=2).info_gap(pi, demo) != r.gap
    assert vm.info_gap(pi, [g.rollout(pi, 0, 3)]) == 0.0


def test_bioirl_runs_with_the_volume_gap(task):
    taught = scot(task, horizon=3)
    demos = taught.demos[:2]
    vm = VolumeTeachingModel(task, 3, n_samples=500)
    pi_star = task.policy_iteration()[2]
    assert vm.info_gap(pi_star, demos) == 0.0  # SCOT's own demonstrations under w*
    n0 = vm.n_estimates
    bio = BIOIRL(lam=2.0, c=50.0, horizon=3, n_samples=20, burn=10, thin=1).fit(
        task, demos, np.random.default_rng(0), teaching=vm
    )
    assert bio.teaching_ is vm and vm.n_estimates - n0 == bio.n_policies_ > 1
    for pol, gap in zip(bio.policies_, bio.info_gaps_, strict=True):
        assert gap == vm.info_gap(pol, demos)
        assert 0.0 <= gap <= 1.0
    np.testing.assert_allclose(
        bio.log_likelihoods_, bio.demo_log_likelihoods_ - 2.0 * bio.info_gaps_, atol=1e-9
    )


def test_bad_inputs_raise_with_expected_and_got(task):
    rng = np.random.default_rng(0)
    cases = [
        (dict(demo_facets=np.zeros(3)), "demo_facets must have shape (m, k) with k >= 1, got (3,)"),
        (dict(teach_facets=np.ones((2, 3))), "teach_facets must have shape (m, 2), got (2, 3)"),
        (dict(demo_facets=[[np.nan, 1.0]]), "demo_facets must be finite, got 1 non-finite"),
        (dict(teach_facets=[[0.0, 0.0]]), "teach_facets must have non-zero rows"),
        (dict(n_samples=1), "n_samples must be an int >= 2, got 1"),
        (dict(n_samples=10.0), "n_samples must be an int >= 2, got 10.0"),
        (dict(rng=0), "rng must be a numpy.random.Generator"),
        (dict(kind="purple"), "kind must be one of ('jaccard', 'dice'), got 'purple'"),
        (dict(measure="l2"), "measure must be one of ('sphere', 'l1'), got 'l2'"),
        (dict(method="mcmc"), "method must be one of ('is', 'plain'), got 'mcmc'"),
        (dict(n_pilot=1), "n_pilot must be an int >= 2, got 1"),
        (dict(tol=0.0), "tol must be a finite number > 0, got 0.0"),
    ]
    for override, msg in cases:
        kw = dict(demo_facets=A2, teach_facets=B2, n_samples=100, rng=rng, **{})
        kw.update(override)
        with pytest.raises(ValueError, match=re.escape(msg)):
            cone_volumes(**kw)
    with pytest.raises(ValueError, match=re.escape("demo_facets must have shape (m, 2)")):
        exact_volumes_2d(A3, A3)
    with pytest.raises(ValueError, match=re.escape("both cones have volume 0")):
        gap_from_volumes(0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match=re.escape("inter must be <= demo and teach")):
        gap_from_volumes(0.1, 0.2, 0.3)
    with pytest.raises(ValueError, match=re.escape("seed must be an int >= 0, got -1")):
        VolumeTeachingModel(task, 3, seed=-1)
    with pytest.raises(ValueError, match=re.escape("kind must be one of")):
        VolumeTeachingModel(task, 3, kind="literal")
    with pytest.raises(ValueError, match=re.escape("BIO-IRL needs deterministic moves")):
        VolumeTeachingModel(
            FeatureGrid.random(FeatureGridConfig(p_success=0.9), np.random.default_rng(0)), 3
        )
