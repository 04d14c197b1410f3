from __future__ import annotations

import re

import numpy as np
import pytest

import scenarios
from swarm.descriptors import (
    Codebook,
    cache_dir,
    codebook_for,
    occupancy_histogram,
    smooth_occupancy,
)
from swarm.env import SwarmEnv
from swarm.scripted import Spinner, WallFollower


def run_scripted(env: SwarmEnv, policy, steps: int, poses=None, seed=0):
    obs = env.reset_arrays(seed=seed, poses=poses)
    sens, acts = [], []
    for _ in range(steps):
        a = policy(obs)
        sens.append(obs.copy())
        acts.append(a)
        obs, *_ = env.step_arrays(a)
    return np.array(sens), np.array(acts)


@pytest.fixture(scope="module")
def maze_book():
    return codebook_for(scenarios.get("maze"), seed=0, rollouts=8)


def test_assign_and_histogram_by_hand():
    book = Codebook(np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]))
    sensors = np.array([[[0.1]], [[0.9]], [[0.2]], [[0.8]]])  # (T=4, n=1, k=1)
    actions = np.array([[[0.0, 0.0]], [[1.0, 1.0]], [[0.0, 0.1]], [[1.0, 0.9]]])
    np.testing.assert_allclose(book.histogram(sensors, actions), [0.5, 0.5])
    sensors[3] = 0.0
    actions[3] = 0.0
    np.testing.assert_allclose(book.histogram(sensors, actions), [0.75, 0.25])


def test_descriptor_sums_to_one_and_is_deterministic(maze_book):
    again = codebook_for(scenarios.get("maze"), seed=0, rollouts=8, cache=False)
    np.testing.assert_array_equal(again.centroids, maze_book.centroids)
    other = codebook_for(scenarios.get("maze"), seed=1, rollouts=8, cache=False)
    assert not np.allclose(other.centroids, maze_book.centroids)
    env = SwarmEnv("maze")
    s, a = run_scripted(env, WallFollower(), 200)
    h = maze_book.histogram(s, a)
    assert h.shape == (16,)
    assert h.sum() == pytest.approx(1.0)
    assert (h >= 0).all()
    s2, a2 = run_scripted(env, WallFollower(), 200)
    np.testing.assert_array_equal(maze_book.histogram(s2, a2), h)
    # a wall follower goes through several sensori-motor states
    assert (h > 0).sum() >= 3


def test_spinning_in_place_gives_a_one_state_histogram(maze_book):
    # in the middle corridor, more than the IR range away from every wall
    env = SwarmEnv("maze")
    s, a = run_scripted(env, Spinner(), 150, poses=np.array([[0.5, 0.375, 0.3]]))
    h = maze_book.histogram(s, a)
    assert np.count_nonzero(h) == 1
    assert h.max() == 1.0


def test_codebook_is_cached_on_disk(maze_book):
    files = list((cache_dir() / "codebooks").glob("maze-*.npz"))
    assert files
    loaded = Codebook.load(files[0])
    assert loaded.centroids.shape == maze_book.centroids.shape


def test_codebook_bad_input(maze_book):
    with pytest.raises(ValueError, match=re.escape("vectors must have shape (N, 10), got (3, 4)")):
        maze_book.assign(np.zeros((3, 4)))
    with pytest.raises(
        ValueError, match=re.escape("need at least d=5 vectors to fit a codebook, got 3")
    ):
        Codebook.fit(np.zeros((3, 2)), 5)
    with pytest.raises(ValueError, match="centroids must be a finite"):
        Codebook(np.array([[np.nan, 1.0]]))


def test_occupancy_histogram_by_hand():
    tracks = np.zeros((2, 2, 3))
    tracks[0, :, :2] = [[0.1, 0.1], [0.9, 0.1]]
    tracks[1, :, :2] = [[0.1, 0.9], [0.1, 0.1]]
    h = occupancy_histogram(tracks, (0, 0, 1, 1), bins=(2, 2))
    # row-major in y then x: (y0,x0), (y0,x1), (y1,x0), (y1,x1)
    np.testing.assert_allclose(h, [0.5, 0.25, 0.25, 0.0])


def test_smooth_occupancy_by_hand():
    # one row of 3 cells, all mass in the middle: a sigma = 1 kernel keeps w0 = 1 there and
    # gives w1 = exp(-1/2) to each neighbour; what falls off the grid is dropped, then renormalized
    h = smooth_occupancy(np.array([0.0, 1.0, 0.0]), (3, 1), 1.0)
    w1 = np.exp(-0.5)
    np.testing.assert_allclose(h, np.array([w1, 1.0, w1]) / (1.0 + 2.0 * w1), rtol=1e-12)
    # the second axis: a 1 x 3 column behaves the same
    v = smooth_occupancy(np.array([0.0, 1.0, 0.0]), (1, 3), 1.0)
    np.testing.assert_allclose(v, h, rtol=1e-12)


def test_smooth_occupancy_keeps_mass_and_sigma_zero_is_identity():
    rng = np.random.default_rng(0)
    h = rng.random(48)
    h /= h.sum()
    np.testing.assert_array_equal(smooth_occupancy(h, (8, 6), 0.0), h)
    s = smooth_occupancy(h, (8, 6), 1.5)
    assert s.shape == (48,) and s.sum() == pytest.approx(1.0) and (s > 0).all()
    # blurring spreads: the largest cell loses mass, the emptiest gains
    assert s.max() < h.max() and s.min() > h.min()


@pytest.mark.parametrize(
    "h, bins, sigma, match",
    [
        (np.ones(5) / 5, (2, 3), 1.0, r"h must have shape \(6,\) for bins \(2, 3\), got \(5,\)"),
        (np.ones(6) / 6, (2, 3), -1.0, r"sigma must be a number of cells in \[0, 100\], got -1.0"),
        (np.ones(6) / 6, (2, 3), float("nan"), r"sigma must be a number of cells in \[0, 100\]"),
        (np.ones(6) / 6, (2, 3), 1e308, r"in \[0, 100\], got 1e\+308"),
    ],
)
def test_smooth_occupancy_refuses_bad_input(h, bins, sigma, match):
    with pytest.raises(ValueError, match=match):
        smooth_occupancy(h, bins, sigma)


def test_assign_is_the_nearest_state_by_euclidean_distance():
    rng = np.random.default_rng(4)
    centroids = rng.normal(size=(5, 3)) * rng.uniform(0.5, 3.0, size=(5, 1))
    vectors = rng.normal(size=(200, 3)) * 2.0
    brute = ((vectors[:, None, :] - centroids[None, :, :]) ** 2).sum(axis=2).argmin(axis=1)
    np.testing.assert_array_equal(Codebook(centroids).assign(vectors), brute)


def test_histogram_pools_robots_and_keeps_unvisited_states():
    # states (0, 0, 0), (2, 0, 0) and a far one never visited; 2 steps x 2 robots, k = 1 sensor.
    # (0.9, 0, 0) is nearer (0, 0, 0) (0.81 against 1.21); the others split 1 : 2.
    book = Codebook(np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [10.0, 10.0, 10.0]]))
    sensors = np.array([[[0.9], [1.2]], [[1.5], [0.1]]])  # (T=2, n=2, k=1)
    actions = np.zeros((2, 2, 2))
    np.testing.assert_allclose(book.histogram(sensors, actions), [0.5, 0.5, 0.0])


def test_occupancy_histogram_on_a_non_square_grid():
    # bounds x in [0, 2], y in [0, 1], bins (4 x cells, 2 y cells) of 0.5 x 0.5; index y * 4 + x.
    # Six samples, one outside the bounds (x = 3) and not counted: the fractions are of the five.
    tracks = np.zeros((2, 3, 3))
    tracks[0, :, :2] = [[0.1, 0.1], [1.9, 0.1], [1.9, 0.1]]  # cells 0, 3, 3
    tracks[1, :, :2] = [[0.6, 0.9], [3.0, 0.5], [1.2, 0.6]]  # cells 5, outside, 6
    h = occupancy_histogram(tracks, (0.0, 0.0, 2.0, 1.0), bins=(4, 2))
    np.testing.assert_allclose(h, [0.2, 0, 0, 0.4, 0, 0.2, 0.2, 0], rtol=1e-15)


@pytest.mark.parametrize("sigma", [0.7, 1.0])
def test_smooth_occupancy_against_a_brute_force_kernel(sigma):
    # a 7 x 4 grid: the kernel exp(-(dx^2 + dy^2) / (2 sigma^2)) over |dx|, |dy| <= round(3 sigma)
    # (scipy's radius int(3 sigma + 0.5)), zero outside the grid, then renormalized
    nx, ny = 7, 4
    h = np.random.default_rng(5).random(nx * ny)
    h /= h.sum()
    y, x = np.divmod(np.arange(nx * ny), nx)
    dx, dy = x[:, None] - x[None, :], y[:, None] - y[None, :]
    radius = int(3.0 * sigma + 0.5)
    kernel = np.exp(-(dx**2 + dy**2) / (2 * sigma**2))
    kernel *= (np.abs(dx) <= radius) & (np.abs(dy) <= radius)
    ref = kernel @ h
    np.testing.assert_allclose(smooth_occupancy(h, (nx, ny), sigma), ref / ref.sum(), rtol=1e-12)


def test_smooth_occupancy_returns_a_new_array():
    h = np.array([0.25, 0.75])
    out = smooth_occupancy(h, (2, 1), 0.0)
    out[0] = 1.0
    np.testing.assert_array_equal(h, [0.25, 0.75])


def test_codebook_fit_is_deterministic_given_its_seed():
    v = np.random.default_rng(3).uniform(size=(300, 3))
    first = Codebook.fit(v, 6, seed=0).centroids
    np.testing.assert_array_equal(Codebook.fit(v, 6, seed=0).centroids, first)
    assert not np.allclose(Codebook.fit(v, 6, seed=1).centroids, first)


def test_codebook_cache_is_keyed_by_seed(maze_book):
    # the fixture cached seed 0; seed 1 must be fitted (and cached) on its own, not loaded
    fitted = codebook_for(scenarios.get("maze"), seed=1, rollouts=8)
    assert not np.allclose(fitted.centroids, maze_book.centroids)
    loaded = codebook_for(scenarios.get("maze"), seed=1, rollouts=8)
    np.testing.assert_array_equal(loaded.centroids, fitted.centroids)
    assert len(list((cache_dir() / "codebooks").glob("maze-*.npz"))) >= 2


def test_histogram_of_no_robot_and_blur_widths_of_numpy_types():
    import numpy as np
    import pytest

    from swarm.descriptors import Codebook, smooth_occupancy

    book = Codebook(np.eye(4))  # 4 states of width k + 2 = 4
    with pytest.raises(ValueError, match="at least one step of one robot"):
        book.histogram(np.zeros((5, 0, 2)), np.zeros((5, 0, 2)))
    h = np.full(6, 1 / 6)
    assert np.allclose(
        smooth_occupancy(h, (3, 2), np.float32(0.5)), smooth_occupancy(h, (3, 2), 0.5)
    )
    with pytest.raises(ValueError, match="sigma must be a number of cells in"):
        smooth_occupancy(h, (3, 2), True)


def test_a_codebook_cached_by_an_older_simulator_is_not_reused(maze_book):
    # the cache key used to name only the configuration and seed: a codebook fitted before the
    # IR readings changed (a ray starting beyond a wall read 0) would have been loaded forever
    import hashlib

    maze = scenarios.get("maze")
    old_key = f"{maze.key}|0|8|20000"
    old = cache_dir() / "codebooks" / f"maze-{hashlib.sha1(old_key.encode()).hexdigest()[:16]}.npz"
    Codebook(np.zeros((16, 10))).save(old)
    got = codebook_for(maze, seed=0, rollouts=8)
    np.testing.assert_array_equal(got.centroids, maze_book.centroids)
    assert not np.allclose(got.centroids, 0.0)
    # and the cache still works, under the key that names the simulator version
    from swarm.descriptors import _SIMULATOR_VERSION

    new_key = f"{_SIMULATOR_VERSION}|{old_key}"
    new = cache_dir() / "codebooks" / f"maze-{hashlib.sha1(new_key.encode()).hexdigest()[:16]}.npz"
    assert new.exists() and _SIMULATOR_VERSION == "sim2"
    np.testing.assert_array_equal(Codebook.load(new).centroids, got.centroids)
    old.unlink()
