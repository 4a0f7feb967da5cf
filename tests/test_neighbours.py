"""Cell-list neighbour search against brute force; overflow detection and recovery."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import isph_jax  # noqa: F401
from isph_jax.neighbours import allocate, grow, update

from .helpers import brute_force_neighbours, square_lattice


def _lists(idx, n):
    idx = np.asarray(idx)
    return [set(row[row < n].tolist()) for row in idx]


@pytest.mark.parametrize("period", [None, 1.0])
def test_random_points_match_brute_force(period, validation):
    rng = np.random.default_rng(0)
    pos = rng.uniform(0, 1, (1500, 2))
    cutoff = 0.06
    spec = allocate(pos, cutoff, ((0, 1), (0, 1)), period)
    idx, overflow, outside = jax.jit(update, static_argnums=1)(jnp.asarray(pos), spec)
    assert not overflow and not outside
    same = _lists(idx, len(pos)) == brute_force_neighbours(pos, cutoff, period)
    validation(
        f"core-neighbours-{'periodic' if period else 'open'}",
        "cell-list neighbour lists, 1500 random points",
        "periodic in x" if period else "open",
        "brute force",
        "identical" if same else "differ",
        same,
        "exact",
    )
    assert same


@pytest.mark.parametrize("period", [None, 0.4])
def test_lattice_matches_brute_force(period):
    dp = 0.01
    pos = square_lattice(40, dp)  # exact lattice: many pairs at exactly dp, 2dp, ...
    cutoff = 2 * 1.2 * dp
    spec = allocate(pos, cutoff, ((0, 0.4), (0, 0.4)), period)
    idx, overflow, _ = update(jnp.asarray(pos), spec)
    assert not overflow
    assert _lists(idx, len(pos)) == brute_force_neighbours(pos, cutoff, period)
    if period is not None:  # periodic in x: every particle of a row has the same count
        counts = np.array([len(s) for s in _lists(idx, len(pos))]).reshape(40, 40)
        assert np.all(counts == counts[:, :1])


def test_too_small_capacity_is_detected_and_recovered():
    rng = np.random.default_rng(2)
    pos = rng.uniform(0, 1, (800, 2))
    cutoff = 0.08
    spec = allocate(pos, cutoff, ((0, 1), (0, 1)), capacity=4)
    _, overflow, _ = update(jnp.asarray(pos), spec)
    assert bool(overflow)
    while bool(overflow):
        spec = grow(spec)
        idx, overflow, _ = update(jnp.asarray(pos), spec)
    assert _lists(idx, len(pos)) == brute_force_neighbours(pos, cutoff)


def test_cell_row_overflow_is_detected():
    # All particles packed into one cell after allocation for a uniform layout.
    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 1, (400, 2))
    spec = allocate(pos, 0.1, ((0, 1), (0, 1)))
    packed = 0.5 + 0.01 * rng.uniform(size=(400, 2))
    _, overflow, _ = update(jnp.asarray(packed), spec)
    assert bool(overflow)


def test_particle_outside_domain_is_flagged():
    pos = np.array([[0.1, 0.1], [0.2, 0.2], [0.5, 0.5]])
    spec = allocate(pos, 0.1, ((0, 1), (0, 1)))
    moved = pos.copy()
    moved[2] = [0.5, 1.7]
    _, _, outside = update(jnp.asarray(moved), spec)
    assert bool(outside)


def test_periodic_positions_outside_the_period_are_wrapped():
    # The same points shifted by whole periods in x have the same neighbours.
    rng = np.random.default_rng(4)
    pos = rng.uniform(0, 1, (1000, 2))
    cutoff = 0.07
    spec = allocate(pos, cutoff, ((0, 1), (0, 1)), 1.0)
    shifted = pos.copy()
    shifted[:, 0] += rng.integers(-2, 3, len(pos))
    idx, overflow, outside = update(jnp.asarray(shifted), spec)
    assert not overflow and not outside
    assert _lists(idx, len(pos)) == brute_force_neighbours(pos, cutoff, 1.0)


def test_bit_selection_is_a_stream_compaction():
    from isph_jax.neighbours import _pack_bits, _select_bits

    rng = np.random.default_rng(5)
    mask = rng.uniform(size=(300, 100)) < rng.uniform(0, 1, (300, 1))
    mask[0], mask[1] = True, False  # full and empty rows
    slots = 40
    columns, count = _select_bits(_pack_bits(jnp.asarray(mask)), slots, 100)
    expected = np.full((300, slots), 100)
    for i, row in enumerate(mask):
        hits = np.flatnonzero(row)[:slots]
        expected[i, : len(hits)] = hits
    np.testing.assert_array_equal(np.asarray(count), mask.sum(axis=1))
    np.testing.assert_array_equal(np.asarray(columns), expected)
