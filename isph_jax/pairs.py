"""Pair geometry over a dense neighbour list, shared by every SPH sum.

An SPH sum ``sum_j A_ij`` is a reduction over axis 1 of ``[n, capacity]``
arrays: the neighbour fields are gathered with :func:`gather` (the sentinel
index ``n`` reads a zero row) and the kernel values of padding slots are zero,
so padding contributes nothing without masks.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .kernels import wendland_c2, wendland_c2_grad_factor
from .neighbours import minimum_image


class Pairs(NamedTuple):
    """Geometry of every (i, j) pair of a neighbour list.

    idx ``[n, c]`` neighbour indices (sentinel n); dx ``[n, c, 2]`` r_i - r_j [m];
    r2 ``[n, c]`` squared distance; w ``[n, c]`` W_ij [1/m^2]; f ``[n, c]``
    (dW/dr)/r [1/m^4], so grad_i W_ij = f dx.
    """

    idx: jnp.ndarray
    dx: jnp.ndarray
    r2: jnp.ndarray
    w: jnp.ndarray
    f: jnp.ndarray

    @property
    def grad_w(self) -> jnp.ndarray:
        """``grad_i W_ij`` ``[n, c, 2]``."""
        return self.f[..., None] * self.dx


def gather(values: jnp.ndarray, idx: jnp.ndarray) -> jnp.ndarray:
    """``values[idx]`` with the sentinel index ``len(values)`` reading zeros."""
    pad = jnp.zeros((1, *values.shape[1:]), values.dtype)
    return jnp.concatenate([values, pad])[idx]


def weighted_neighbour_sum(weights_t: jnp.ndarray, values: jnp.ndarray, idx_t: jnp.ndarray) -> jnp.ndarray:
    """``sum_j w_ij v_j`` ``[n]`` from the transposed lists ``weights_t``, ``idx_t`` ``[c, n]`` and ``values`` ``[n]``.

    The same sum as ``jnp.sum(weights * gather(values, idx), axis=1)``, taken as
    one length-``n`` gather per neighbour slot: XLA on CPU runs c such 1-D
    gathers about four times faster than one ``[n, c]`` gather fused with the
    reduction (measured at n = 7,080, c = 29: 58 against 230 - 320 us), which
    matters inside the CG iterations of the pressure solve.
    """
    padded = jnp.concatenate([values, jnp.zeros((1,), values.dtype)])
    total = jnp.zeros(values.shape, jnp.result_type(weights_t, values))
    for k in range(idx_t.shape[0]):
        total = total + weights_t[k] * padded.at[idx_t[k]].get(mode="promise_in_bounds")
    return total


def pair_geometry(positions: jnp.ndarray, idx: jnp.ndarray, h, periodic_length: float | None) -> Pairs:
    """Kernel values and gradients of all listed pairs at ``positions`` ``[n, 2]``."""
    valid = idx < positions.shape[0]
    dx = minimum_image(positions[:, None, :] - gather(positions, idx), periodic_length)
    dx = jnp.where(valid[..., None], dx, 0.0)
    r2 = jnp.sum(dx * dx, axis=-1)
    w = jnp.where(valid, wendland_c2(r2, h), 0.0)
    f = jnp.where(valid, wendland_c2_grad_factor(r2, h), 0.0)
    return Pairs(idx, dx, r2, w, f)


def moment_matrix(pairs: Pairs, v_j) -> jnp.ndarray:
    """``B_i = sum_j v_j grad_i W_ij (x) (r_j - r_i)`` ``[n, 2, 2]`` for pair weights ``v_j`` ``[n, c]`` (volumes).

    Symmetric (``grad_i W_ij = f_ij dx_ij``); the identity times the lattice's
    gradient factor for a full, undisturbed support. The matrix a renormalised
    gradient inverts (Bonet & Lok 1999), and whose trace is ``div r``.
    """
    return jnp.einsum("nc,nca,ncb->nab", v_j, pairs.grad_w, -pairs.dx)
