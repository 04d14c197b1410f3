"""Tests for swarm.learners.archive: storage, the best policy, validation, array round trip."""

from __future__ import annotations

import re

import numpy as np
import pytest

from swarm.learners.archive import Archive
from swarm.learners.ranking import RankingSVM


def small_archive() -> Archive:
    archive = Archive()
    archive.add_policy([0.1, 0.2, 0.3], [1.0, 0.0], policy_id="a")
    archive.add_policy([0.4, 0.5, 0.6], [0.0, 1.0], policy_id="b")
    archive.add_policy(None, [0.5, 0.5], policy_id="gossip")
    archive.add_constraint(1, 0, teacher="alice", weight=0.9)
    archive.add_constraint(2, 1, teacher="bob")
    archive.add_tie(0, 2, teacher="carol", weight=0.25)
    return archive


def test_policies_are_indexed_in_order_with_arrays_of_the_right_shape() -> None:
    archive = Archive()
    assert len(archive) == 0
    assert archive.descriptors.shape == (0, 0)
    assert archive.constraints.shape == (0, 2)
    assert archive.weights.shape == (0,)
    assert archive.best is None
    assert archive.add_policy(np.arange(4.0), [0.25, 0.75]) == 0
    assert archive.add_policy(np.ones(4), [0.5, 0.5]) == 1
    assert len(archive) == 2
    assert archive.theta_dim == 4 and archive.descriptor_dim == 2
    np.testing.assert_array_equal(archive.thetas, [[0, 1, 2, 3], [1, 1, 1, 1]])
    np.testing.assert_array_equal(archive.descriptors, [[0.25, 0.75], [0.5, 0.5]])
    assert archive.thetas.dtype == np.float64
    assert archive.policy_ids == ("0", "1")
    assert archive.index_of("1") == 1


def test_constraints_ties_weights_and_teachers() -> None:
    archive = small_archive()
    np.testing.assert_array_equal(archive.constraints, [[1, 0], [2, 1]])
    assert archive.constraints.dtype == np.int64
    np.testing.assert_array_equal(archive.weights, [0.9, 1.0])
    assert archive.constraint_teachers == ("alice", "bob")
    np.testing.assert_array_equal(archive.ties, [[0, 2]])
    np.testing.assert_array_equal(archive.tie_weights, [0.25])
    assert archive.tie_teachers == ("carol",)
    assert archive.n_constraints == 2 and archive.n_ties == 1


def test_descriptor_only_policy_has_a_nan_theta_row() -> None:
    archive = small_archive()
    np.testing.assert_array_equal(archive.has_theta, [True, True, False])
    assert np.all(np.isnan(archive.thetas[2]))
    np.testing.assert_array_equal(archive.thetas[:2], [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])


def test_arrays_are_read_only_and_refresh_after_changes() -> None:
    archive = small_archive()
    d = archive.descriptors
    with pytest.raises(ValueError, match="read-only"):
        d[0, 0] = 5.0
    archive.add_policy([0.0, 0.0, 0.0], [2.0, 2.0])
    assert archive.descriptors.shape == (4, 2)
    assert d.shape == (3, 2)  # the old snapshot is unchanged


def test_best_follows_the_winner_against_the_current_best() -> None:
    archive = Archive()
    for phi in ([0.0], [1.0], [2.0], [3.0], [4.0]):
        archive.add_policy([0.0], phi)
    archive.add_constraint(0, 1)  # no best yet: the first winner becomes pi_t
    assert archive.best == 0
    archive.add_constraint(0, 2)  # pi_t defends
    assert archive.best == 0
    archive.add_constraint(3, 0)  # a challenger beats pi_t
    assert archive.best == 3
    archive.add_constraint(4, 1)  # a constraint not involving pi_t leaves it alone
    assert archive.best == 3
    archive.add_tie(3, 4)  # ties never move it
    assert archive.best == 3
    archive.add_constraint(4, 3, update_best=False)
    assert archive.best == 3
    archive.set_best(1)
    assert archive.best == 1
    archive.set_best(None)
    assert archive.best is None


def test_round_trip_through_arrays_and_npz(tmp_path) -> None:
    archive = small_archive()
    archive.set_best(0)  # not what the update rule gives: the explicit value must survive
    arrays = archive.to_arrays()
    assert all(a.dtype != object for a in arrays.values())
    path = tmp_path / "archive.npz"
    np.savez(path, **arrays)
    with np.load(path, allow_pickle=False) as loaded:
        back = Archive.from_arrays(loaded)
    for key, value in arrays.items():
        np.testing.assert_array_equal(back.to_arrays()[key], value, err_msg=key)
    assert back.best == 0
    assert back.policy_ids == ("a", "b", "gossip")
    assert back.constraint_teachers == ("alice", "bob")
    np.testing.assert_array_equal(back.has_theta, [True, True, False])


def test_round_trip_of_an_empty_archive_keeps_its_dimensions() -> None:
    archive = Archive(theta_dim=7, descriptor_dim=3)
    back = Archive.from_arrays(archive.to_arrays())
    assert back.theta_dim == 7 and back.descriptor_dim == 3 and len(back) == 0
    assert back.best is None
    back.add_policy(None, [1.0, 2.0, 3.0])
    assert back.thetas.shape == (1, 7)


def test_archive_arrays_feed_the_ranking_svm() -> None:
    archive = Archive()
    archive.add_policy([1.0], [2.0, 0.0])
    archive.add_policy([2.0], [0.0, 0.0])
    archive.add_constraint(0, 1)
    model = RankingSVM(C=10.0).fit(archive.descriptors, archive.constraints, archive.weights)
    np.testing.assert_allclose(model.w_, [0.5, 0.0], atol=1e-15)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda a: a.add_policy([1.0, 2.0], [0.0, 1.0]), "theta must have shape (3,), got (2,)"),
        (lambda a: a.add_policy([1.0, 2.0, 3.0], [0.0]), "phi must have shape (2,), got (1,)"),
        (
            lambda a: a.add_policy([[1.0, 2.0, 3.0]], [0.0, 1.0]),
            "theta must have shape (3,), got (1, 3)",
        ),
        (lambda a: a.add_policy([1.0, np.nan, 3.0], [0.0, 1.0]), "theta must be finite"),
        (lambda a: a.add_policy([1.0, 2.0, 3.0], [np.inf, 1.0]), "phi must be finite"),
        (
            lambda a: a.add_policy([1.0, 2.0, 3.0], [0.0, 1.0], policy_id="a"),
            "policy_id must be unique, got 'a' already used by policy 0",
        ),
        (
            lambda a: a.add_policy([1.0, 2.0, 3.0], [0.0, 1.0], policy_id=5),
            "policy_id must be a str or None, got 5",
        ),
        (
            lambda a: a.add_constraint(0, 0),
            "a constraint needs two different policies, got winner == loser == 0",
        ),
        (lambda a: a.add_constraint(0, 3), "loser must be a policy index in [0, 3), got 3"),
        (lambda a: a.add_constraint(-1, 0), "winner must be a policy index in [0, 3), got -1"),
        (lambda a: a.add_constraint(1.0, 0), "winner must be an integer policy index, got 1.0"),
        (lambda a: a.add_constraint(True, 0), "winner must be a policy index, got True"),
        (lambda a: a.add_constraint(0, 1, weight=0.0), "weight must be in (0, 1], got 0.0"),
        (lambda a: a.add_constraint(0, 1, weight=1.5), "weight must be in (0, 1], got 1.5"),
        (
            lambda a: a.add_constraint(0, 1, weight=float("nan")),
            "weight must be in (0, 1], got nan",
        ),
        (lambda a: a.add_constraint(0, 1, teacher=3), "teacher must be a str, got 3"),
        (lambda a: a.add_tie(2, 2), "a tie needs two different policies, got i == j == 2"),
        (lambda a: a.add_tie(0, 9), "j must be a policy index in [0, 3), got 9"),
        (lambda a: a.set_best(3), "best must be a policy index in [0, 3), got 3"),
        (lambda a: a.index_of("zzz"), "policy_id must name a stored policy, got 'zzz' (3 stored)"),
        # a skip records nothing, but not about policies that are not stored
        (lambda a: a.add_verdict(0, 7, "skip"), "j must be a policy index in [0, 3), got 7"),
        (lambda a: a.add_verdict(-1, 0, "skip"), "i must be a policy index in [0, 3), got -1"),
        # numpy's str arrays (to_arrays) drop trailing NULs: "p\x00" would come back "p"
        (
            lambda a: a.add_policy([1.0, 2.0, 3.0], [0.0, 1.0], policy_id="p\x00"),
            "policy_id must not contain NUL characters, got 'p\\x00'",
        ),
        (
            lambda a: a.add_constraint(0, 1, teacher="t\x00"),
            "teacher must not contain NUL characters, got 't\\x00'",
        ),
        (
            lambda a: a.add_tie(0, 1, teacher="\x00"),
            "teacher must not contain NUL characters, got '\\x00'",
        ),
    ],
)
def test_bad_input_is_rejected_and_changes_nothing(call, message: str) -> None:
    archive = small_archive()
    before = archive.to_arrays()
    with pytest.raises(ValueError, match=re.escape(message)):
        call(archive)
    after = archive.to_arrays()
    for key, value in before.items():
        np.testing.assert_array_equal(after[key], value, err_msg=key)


def test_theta_none_needs_a_known_dimension() -> None:
    with pytest.raises(
        ValueError, match=re.escape("theta may be None only once theta_dim is known")
    ):
        Archive().add_policy(None, [1.0])
    with pytest.raises(
        ValueError, match=re.escape("theta_dim must be a positive integer or None, got 0")
    ):
        Archive(theta_dim=0)


def test_from_arrays_validates_again() -> None:
    arrays = small_archive().to_arrays()
    broken = dict(arrays, constraints=np.array([[0, 7], [2, 1]]))
    with pytest.raises(
        ValueError, match=re.escape("loser must be a policy index in [0, 3), got 7")
    ):
        Archive.from_arrays(broken)
    missing = {k: v for k, v in arrays.items() if k != "ties"}
    with pytest.raises(ValueError, match=re.escape("missing ['ties']")):
        Archive.from_arrays(missing)
    short = dict(arrays, weights=np.array([1.0]))
    with pytest.raises(
        ValueError, match=re.escape("must have shapes (m, 2), (m,), (m,), got (2, 2), (1,), (2,)")
    ):
        Archive.from_arrays(short)


def test_add_verdict_maps_each_verdict_to_its_record() -> None:
    archive = Archive()
    for phi in ([1.0, 0.0], [0.0, 1.0], [0.5, 0.5]):
        archive.add_policy([0.0], phi)
    archive.add_verdict(0, 1, "a", teacher="alice", weight=0.5)  # 0 preferred; first winner best
    archive.add_verdict(0, 2, "b", teacher="bob")  # 2 preferred over the best 0: 2 is best
    archive.add_verdict(1, 2, "b", teacher="carol", update_best=False)
    archive.add_verdict(1, 2, "tie", teacher="dan", weight=0.25)
    archive.add_verdict(0, 1, "skip", teacher="eve")  # nothing recorded
    np.testing.assert_array_equal(archive.constraints, [[0, 1], [2, 0], [2, 1]])
    np.testing.assert_array_equal(archive.weights, [0.5, 1.0, 1.0])
    np.testing.assert_array_equal(archive.ties, [[1, 2]])
    assert archive.best == 2
    with pytest.raises(ValueError, match="verdict must be one of a, b, tie, skip, got 'c'"):
        archive.add_verdict(0, 1, "c")
    assert len(archive.constraints) == 3
