"""Fixed-capacity cell-list neighbour search.

The factory split follows jax-md's ``partition.neighbor_list``: :func:`allocate`
runs on the host, looks at a configuration and picks the static sizes (cell
grid, how many particles a row of three cells may hold, how many neighbours a
particle may have); :func:`update` is a pure, jit-compatible function of the
positions that fills a dense ``[n, capacity]`` index array and reports an
overflow flag instead of silently dropping neighbours. The driver checks the
flag and calls :func:`allocate` again with more room.

Algorithm (all on device, no scatter in the SPH sums that use the result):

1. cell of each particle on a grid of cells at least ``cutoff`` wide;
2. particles sorted by cell id (row-major, x fastest; one sort of
   ``cell * n + index`` keys), cell start/end offsets from a histogram;
3. in sorted order, the three cells ``(ix-1, ix, ix+1)`` of one row are one
   contiguous range, so the candidates of a particle are three windows (one
   per row ``iz-1, iz, iz+1``) of ``row_capacity`` consecutive sorted
   particles, read as contiguous slices of the sorted x and z coordinates;
   with periodicity in x, where a row's range wraps the window holds the part
   that does not wrap, then the wrapped cell;
4. the lists are built directly in particle order (nothing is reordered at
   the end): the candidates within ``cutoff`` are packed into 32-bit masks,
   slot ``s`` of a row takes the ``(s+1)``-th set bit (popcount binary search,
   elementwise only, no scatter) and one gather of the sort permutation turns
   it into a particle index; the slots past the count hold the sentinel ``n``.

Slots keep the candidate order (row ``iz-1`` first, cells by x, particles by
index inside a cell).
The list is "full" (each pair appears in both rows) and includes the particle
itself, so an SPH sum is a reduction over axis 1 of gathered arrays.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class NeighbourSpec(NamedTuple):
    """Static description of the cell grid and capacities (hashable).

    ``origin``/``cell_size``: lower-left corner of the grid and cell widths [m];
    ``shape``: number of cells (ncx, ncz); ``periodic_length``: period in x [m]
    or ``None``; ``row_capacity``: most particles in three consecutive cells of a
    row; ``capacity``: most neighbours (self included) per particle.
    """

    n: int
    cutoff: float
    origin: tuple[float, float]
    cell_size: tuple[float, float]
    shape: tuple[int, int]
    periodic_length: float | None
    row_capacity: int
    capacity: int


def minimum_image(dx: jnp.ndarray, periodic_length: float | None) -> jnp.ndarray:
    """Displacements ``[..., 2]`` wrapped to the nearest periodic image in x."""
    if periodic_length is None:
        return dx
    L = periodic_length
    return dx.at[..., 0].set(dx[..., 0] - L * jnp.round(dx[..., 0] / L))


def allocate(
    positions: np.ndarray,
    cutoff: float,
    bounds: tuple[tuple[float, float], tuple[float, float]],
    periodic_length: float | None = None,
    capacity: int | None = None,
    growth: float = 1.5,
) -> NeighbourSpec:
    """Choose grid and capacities for ``positions`` ``[n, 2]`` (host side).

    ``bounds = ((xmin, xmax), (zmin, zmax))`` is the domain the particles may
    occupy; a particle outside it raises the overflow flag of :func:`update`
    (the driver reports it as having left the domain). With
    ``periodic_length`` the grid spans ``[xmin, xmin + periodic_length)`` and
    the cells are widened so that a whole number of them fits the period.
    ``capacity`` (neighbours per particle) and the row capacity default to
    ``growth`` times what the given configuration needs.
    """
    positions = np.asarray(positions, dtype=np.float64)
    n = len(positions)
    (xmin, xmax), (zmin, zmax) = bounds
    if periodic_length is not None:
        ncx = math.floor(periodic_length / cutoff)
        if ncx < 3:
            raise ValueError(
                f"periodic length {periodic_length} m holds fewer than three cells of the kernel support {cutoff} m"
            )
        csx = periodic_length / ncx
    else:
        ncx = max(1, math.ceil((xmax - xmin) / cutoff))
        csx = cutoff
    ncz = max(1, math.ceil((zmax - zmin) / cutoff))
    csz = cutoff

    ix = np.floor((positions[:, 0] - xmin) / csx).astype(np.int64)
    if periodic_length is not None:
        ix %= ncx
    iz = np.floor((positions[:, 1] - zmin) / csz).astype(np.int64)
    ix = np.clip(ix, 0, ncx - 1)
    iz = np.clip(iz, 0, ncz - 1)
    counts = np.zeros((ncz, ncx), dtype=np.int64)
    np.add.at(counts, (iz, ix), 1)
    if periodic_length is None:
        padded = np.pad(counts, ((0, 0), (1, 1)))
        rows = padded[:, :-2] + padded[:, 1:-1] + padded[:, 2:]
    else:
        rows = np.roll(counts, 1, axis=1) + counts + np.roll(counts, -1, axis=1)
    row_capacity = max(4, math.ceil(growth * rows.max()))

    if capacity is None:
        from scipy.spatial import cKDTree

        if periodic_length is not None:
            wrapped = positions.copy()
            wrapped[:, 0] = (wrapped[:, 0] - xmin) % periodic_length
            wrapped[:, 1] -= wrapped[:, 1].min()
            # A z period longer than twice the extent never wraps a pair.
            tree = cKDTree(wrapped, boxsize=(periodic_length, 2 * wrapped[:, 1].max() + 4 * cutoff))
            pts = wrapped
        else:
            tree = cKDTree(positions)
            pts = positions
        most = max(len(c) for c in tree.query_ball_point(pts, cutoff * (1 - 1e-12)))
        capacity = math.ceil(growth * most)
    capacity = min(int(capacity), 3 * row_capacity)
    return NeighbourSpec(
        n=n,
        cutoff=float(cutoff),
        origin=(float(xmin), float(zmin)),
        cell_size=(float(csx), float(csz)),
        shape=(ncx, ncz),
        periodic_length=None if periodic_length is None else float(periodic_length),
        row_capacity=row_capacity,
        capacity=capacity,
    )


def grow(spec: NeighbourSpec, factor: float = 1.5) -> NeighbourSpec:
    """The same grid with both capacities enlarged by ``factor``."""
    row = math.ceil(factor * spec.row_capacity)
    return spec._replace(row_capacity=row, capacity=min(math.ceil(factor * spec.capacity), 3 * row))


def cell_coordinates(positions: jnp.ndarray, spec: NeighbourSpec):
    """Integer cell coordinates ``(ix, iz)`` and a flag for particles off the grid."""
    (x0, z0), (csx, csz), (ncx, ncz) = spec.origin, spec.cell_size, spec.shape
    ix = jnp.floor((positions[:, 0] - x0) / csx).astype(jnp.int32)
    iz = jnp.floor((positions[:, 1] - z0) / csz).astype(jnp.int32)
    if spec.periodic_length is not None:
        ix = jnp.mod(ix, ncx)
    outside = (ix < 0) | (ix >= ncx) | (iz < 0) | (iz >= ncz)
    return jnp.clip(ix, 0, ncx - 1), jnp.clip(iz, 0, ncz - 1), outside


def _sort_by_cell(key: jnp.ndarray, nkeys: int) -> jnp.ndarray:
    """Stable ``argsort`` of integer ``key`` (values in ``[0, nkeys)``), int32.

    Sorting one array of ``key * n + index`` is a single-operand sort, several
    times faster on CPU than ``jnp.argsort`` (which sorts key/index pairs).
    """
    n = key.shape[0]
    if nkeys * n < 2**31:
        dtype = jnp.int32
    elif jax.config.jax_enable_x64:
        dtype = jnp.int64
    else:
        return jnp.argsort(key).astype(jnp.int32)
    packed = key.astype(dtype) * n + jnp.arange(n, dtype=dtype)
    return (jnp.sort(packed) % n).astype(jnp.int32)


def _windows(values: jnp.ndarray, start: jnp.ndarray, length: int) -> jnp.ndarray:
    """``values[start[i] : start[i] + length]`` for each ``i``, ``[len(start), length]``.

    A vmapped dynamic slice lowers to a gather of contiguous slices, which XLA
    fuses into its consumer; gathering the same elements one index at a time
    is several times slower on CPU. ``values`` must be padded so that no slice
    runs off its end (a dynamic slice would silently shift back).
    """
    return jax.vmap(lambda s: jax.lax.dynamic_slice_in_dim(values, s, length))(start)


def _pack_bits(mask: jnp.ndarray) -> list[jnp.ndarray]:
    """Bool ``[n, m]`` as ``ceil(m / 32)`` uint32 words ``[n]`` (bit ``b`` of word ``w`` is column ``32 w + b``).

    Written as shifts and ORs of columns rather than a reduction over a reshaped
    axis: XLA turns this into one elementwise loop, a minor-axis reduction is
    much slower on CPU.
    """
    n, m = mask.shape
    words = []
    for w in range(-(-m // 32)):
        word = jnp.zeros(n, jnp.uint32)
        for b in range(min(32, m - 32 * w)):
            word = word | (mask[:, 32 * w + b].astype(jnp.uint32) << b)
        words.append(word)
    return words


def _select_bits(words: list[jnp.ndarray], slots: int, sentinel: int):
    """Column of the ``(k+1)``-th set bit of each row, for ``k < slots``, and the number of set bits.

    ``words`` as from :func:`_pack_bits`. Returns ``(columns [n, slots] int32,
    count [n] int32)``; a slot past the row's count gets ``sentinel``. This is
    a stream compaction done with elementwise operations only (no scatter: XLA's
    CPU scatter is serial; no sort): the word holding the bit, then a binary
    search on the popcount of the word's lower half, quarter, ...
    """
    n = words[0].shape[0]
    k = jnp.arange(slots, dtype=jnp.int32)[None, :]
    rank = jnp.broadcast_to(k, (n, slots))  # rank of the wanted bit inside `word`
    word = jnp.zeros((n, slots), jnp.uint32)
    column = jnp.zeros((n, slots), jnp.int32)
    count = jnp.zeros((n, 1), jnp.int32)  # set bits in the words before this one
    for w, bits in enumerate(words):
        here = jax.lax.population_count(bits).astype(jnp.int32)[:, None]
        inside = (k >= count) & (k < count + here)
        word = jnp.where(inside, bits[:, None], word)
        rank = jnp.where(inside, k - count, rank)
        column = jnp.where(inside, 32 * w, column)
        count = count + here
    for width in (16, 8, 4, 2, 1):
        low = jax.lax.population_count(word & jnp.uint32((1 << width) - 1)).astype(jnp.int32)
        up = rank >= low
        rank = jnp.where(up, rank - low, rank)
        word = jnp.where(up, word >> width, word)
        column = jnp.where(up, column + width, column)
    return jnp.where(k < count, column, sentinel), count[:, 0]


def update(positions: jnp.ndarray, spec: NeighbourSpec):
    """Neighbour indices of ``positions`` ``[n, 2]``.

    Returns ``(indices [n, capacity] int32, overflow bool, outside bool)``.
    ``indices`` lists, for each particle, every particle (itself included)
    closer than ``spec.cutoff``, padded with the sentinel ``n``. ``overflow``
    is true when a row of cells or a particle's list did not fit (the list is
    then incomplete and must be rebuilt with :func:`grow`); ``outside`` is true
    when a particle is off the grid (its neighbours are then not searched).
    Neighbour selection is not differentiable and carries no gradient.
    """
    positions = jax.lax.stop_gradient(positions)
    n, cap, rcap = spec.n, spec.capacity, spec.row_capacity
    ncx, ncz = spec.shape
    ix, iz, outside = cell_coordinates(positions, spec)
    # Cell ids on a grid padded by one cell on every side so that ix +- 1 and
    # iz +- 1 never index outside (padding cells are empty).
    pw = ncx + 2
    pcid = (iz + 1) * pw + (ix + 1)
    order = _sort_by_cell(pcid, pw * (ncz + 2))
    counts = jnp.zeros(pw * (ncz + 2), jnp.int32).at[pcid].add(1)
    # Offsets into the sorted coordinates, which are padded with rcap entries on
    # both sides so that every window below stays inside.
    ends = jnp.cumsum(counts) + rcap
    starts = ends - counts
    pad = jnp.zeros(rcap, positions.dtype)
    sorted_x = jnp.concatenate([pad, positions[order, 0], pad])
    sorted_z = jnp.concatenate([pad, positions[order, 1], pad])

    # Rows are in particle order; the candidates of row dz are the window of
    # rcap sorted particles from `first`; with periodicity, those from `split`
    # on are the wrapped cell instead, at `second + k`.
    k = jnp.arange(rcap, dtype=jnp.int32)[None, :]
    x, z = positions[:, 0:1], positions[:, 1:2]
    within, windows, row_overflow = [], [], jnp.array(False)
    for dz in (-1, 0, 1):
        row = pcid + dz * pw
        if spec.periodic_length is None:
            first, total = starts[row - 1], ends[row + 1] - starts[row - 1]
            split = second = None
            cx, cz = _windows(sorted_x, first, rcap), _windows(sorted_z, first, rcap)
        else:
            # The part of the row that does not wrap, then the wrapped cell (if any).
            left = jnp.where(ix == 0, row, row - 1)
            right = jnp.where(ix == ncx - 1, row, row + 1)
            wrap = jnp.where(ix == 0, row + ncx - 1, row - ncx + 1)
            has_wrap = (ix == 0) | (ix == ncx - 1)
            first, split = starts[left], ends[right] - starts[left]
            second = starts[wrap] - split
            total = split + jnp.where(has_wrap, ends[wrap] - starts[wrap], 0)
            in_first = k < split[:, None]
            cx = jnp.where(in_first, _windows(sorted_x, first, rcap), _windows(sorted_x, second, rcap))
            cz = jnp.where(in_first, _windows(sorted_z, first, rcap), _windows(sorted_z, second, rcap))
        rx, rz = x - cx, z - cz
        if spec.periodic_length is not None:
            rx = rx - spec.periodic_length * jnp.round(rx / spec.periodic_length)
        within.append((k < total[:, None]) & (rx * rx + rz * rz < spec.cutoff**2))
        windows.append((first, split, second))
        row_overflow = row_overflow | jnp.any(total > rcap)

    # Compact: slot s takes the column of the (s+1)-th candidate within cutoff.
    within = jnp.concatenate(within, axis=1)  # [n, 3 rcap]
    column, count = _select_bits(_pack_bits(within), cap, within.shape[1])
    # Column -> index into the padded sorted arrays -> particle index.
    window = column // rcap
    offset = column - window * rcap
    sorted_index = jnp.zeros_like(column)
    for w, (first, split, second) in enumerate(windows):
        start = first[:, None] if split is None else jnp.where(offset < split[:, None], first[:, None], second[:, None])
        sorted_index = jnp.where(window == w, start + offset, sorted_index)
    indices = jnp.where(column < within.shape[1], order[jnp.clip(sorted_index - rcap, 0, n - 1)], n)
    overflow = row_overflow | jnp.any(count > cap)
    return indices, overflow, jnp.any(outside)
