"""Wendland C2 smoothing kernel in two dimensions (PHYSICS.md section 2).

    W(q) = 7 / (4 pi h^2) (1 - q/2)^4 (2 q + 1),   q = r / h,  0 <= q <= 2

The gradient is returned as the scalar factor ``F(r) = (dW/dr) / r`` so that
``grad_i W_ij = F(r_ij) (r_i - r_j)``. For Wendland C2,

    dW/dr / r = -35 / (4 pi h^4) (1 - q/2)^3,

which is finite at r = 0: a particle's own entry in its neighbour list
contributes W(0) to density sums and nothing to gradient sums, with no special
case. Both functions take the squared distance so that no square root of zero
is differentiated (its derivative is infinite and would turn a reverse-mode
gradient into NaN).
"""

from __future__ import annotations

import math

import jax.numpy as jnp

SUPPORT = 2.0
"""Support radius in units of the smoothing length h."""


def _q(r2, h, xp=jnp):
    # Safe square root: the where() keeps d sqrt/d r2 finite at r2 = 0.
    positive = r2 > 0
    r = xp.where(positive, xp.sqrt(xp.where(positive, r2, 1.0)), 0.0)
    return r / h


def wendland_c2(r2, h, xp=jnp):
    """Kernel value W for squared distance ``r2`` [m^2] and smoothing length ``h`` [m].

    ``xp=numpy`` evaluates it on the host (measurements on frames, whose array
    shapes change from frame to frame and would each compile anew in jax).
    """
    q = _q(r2, h, xp)
    t = xp.clip(1.0 - 0.5 * q, 0.0, None)
    return (7.0 / (4.0 * math.pi)) / h**2 * t**4 * (2.0 * q + 1.0)


def wendland_c2_grad_factor(r2, h):
    """``(dW/dr) / r`` [1/m^4]; multiply by ``r_i - r_j`` to get ``grad_i W_ij``."""
    q = _q(r2, h)
    t = jnp.clip(1.0 - 0.5 * q, 0.0, None)
    return -(35.0 / (4.0 * math.pi)) / h**4 * t**3


ARRANGEMENTS = ("hexagonal", "square")


def lattice_offsets(arrangement: str, count: int):
    """Points of an infinite lattice of unit particle area around the origin, ``[m, 2]`` (numpy).

    ``square``: spacing 1. ``hexagonal``: nearest-neighbour distance
    ``sqrt(2 / sqrt(3)) = 1.0746`` and row spacing ``sqrt(3)/2`` of that, so that
    each particle again occupies unit area (mass ``rho dp^2`` either way).
    ``count`` rows and columns each side of the origin.
    """
    import numpy as np

    k = np.arange(-count, count + 1)
    i, j = np.meshgrid(k, k)
    if arrangement == "square":
        x, z = i.astype(float), j.astype(float)
    elif arrangement == "hexagonal":
        a = math.sqrt(2.0 / math.sqrt(3.0))
        x, z = a * (i + 0.5 * (j % 2)), a * math.sqrt(3.0) / 2.0 * j
    else:
        raise ValueError(f"arrangement = {arrangement!r}; allowed: {', '.join(ARRANGEMENTS)}")
    return np.stack([x.ravel(), z.ravel()], axis=1)


def _support_points(s: float, arrangement: str):
    """Lattice points (spacing ``s`` in units of h) out to beyond the support, ``[m, 2]``."""
    return s * lattice_offsets(arrangement, math.ceil(SUPPORT / (0.8 * s)) + 2)


def _lattice(spacing_over_h: float, arrangement: str):
    import numpy as np

    s = float(spacing_over_h)
    pts = _support_points(s, arrangement)
    x = pts[:, 0]
    r2 = np.sum(pts * pts, axis=1)
    t = np.clip(1.0 - 0.5 * np.sqrt(r2), 0.0, None)
    w = (7.0 / (4.0 * math.pi)) * t**4 * (2.0 * np.sqrt(r2) + 1.0)  # h = 1
    f = -(35.0 / (4.0 * math.pi)) * t**3
    return s, x, r2, w, f


def lattice_kernel_sum(spacing_over_h: float, arrangement: str = "hexagonal") -> float:
    """``dp^2 sum_j W_ij`` over an infinite lattice of particle area dp^2, dp = ``spacing_over_h`` h.

    A discrete partition of unity: close to, but not exactly, 1 (at h = 1.2 dp:
    1.0149 hexagonal, 1.0180 square). Used to normalise summation densities and as the free-surface
    reference (PHYSICS.md section 6), so that an undisturbed lattice has exactly
    the reference density. Computed in float64 with numpy on the host.
    """
    s, _, _, w, _ = _lattice(spacing_over_h, arrangement)
    return float(s**2 * w.sum())


def lattice_gradient_factor(spacing_over_h: float, arrangement: str = "hexagonal") -> float:
    """``c`` with ``sum_j V_j (r_j - r_i) (x) grad_i W_ij = -c I`` on the full lattice.

    An SPH gradient of a linear field is ``c`` times the exact one (at h = 1.2 dp:
    0.963 hexagonal, 0.964 square), i.e. pressure gradients 3.6 % too weak, so that still water
    would settle 3.7 % above hydrostatic. Dividing gradient-type sums by ``c``
    makes them exact for linear fields on the undisturbed lattice.
    """
    s, x, _, _, f = _lattice(spacing_over_h, arrangement)
    return float(-(s**2) * (f * x * x).sum())


def lattice_laplacian_factor(spacing_over_h: float, arrangement: str = "hexagonal", eta_over_h: float = 0.1) -> float:
    """``l`` such that the Shao & Lo / Morris Laplacian of ``x^2`` on the full lattice is ``2 l``.

    0.953 at h = 1.2 dp (both arrangements); dividing the Laplacian sums (PPE and viscosity) by
    ``l`` makes them exact for quadratic fields on the undisturbed lattice.
    """
    s, x, r2, _, f = _lattice(spacing_over_h, arrangement)
    return float(-(s**2) * (f * r2 * x * x / (r2 + eta_over_h**2)).sum())


def _pair_potential_hessian(spacing_over_h: float, arrangement: str):
    """Lattice points ``R_j`` ``[m, 2]`` within the support and ``Phi(R_j)`` ``[m, 2, 2]``, the Hessian of W there (h = 1)."""
    import numpy as np

    s = float(spacing_over_h)
    pts = _support_points(s, arrangement)
    r = np.linalg.norm(pts, axis=1)
    keep = (r > 0) & (r < SUPPORT)
    pts, r = pts[keep], r[keep]
    t = 1.0 - 0.5 * r
    d1 = -(35.0 / (4.0 * math.pi)) * t**3 * r  # dW/dr, h = 1
    d2 = (7.0 / (4.0 * math.pi)) * (-5.0 * t**3 + 7.5 * r * t**2)  # d2W/dr2
    n = pts / r[:, None]
    nn = n[:, :, None] * n[:, None, :]
    return pts, d2[:, None, None] * nn + (d1 / r)[:, None, None] * (np.eye(2) - nn)


def lattice_pressure_stiffness(spacing_over_h: float, arrangement: str = "hexagonal", samples: int = 33) -> float:
    """Smallest eigenvalue over wave vectors of the lattice's stiffness under a uniform pressure.

    With a uniform pressure P the symmetric pressure gradient (PHYSICS.md
    section 4) is the force of the pair potential ``(2 P m / rho^2) W(r)``, so
    small particle displacements ``u exp(i k . R)`` obey ``d2u/dt2 = -(2 P m /
    rho^2) D(k) u`` with ``D(k) = sum_j (1 - cos k . R_j) Phi(R_j)`` and
    ``Phi = W'' r r^T/r^2 + (W'/r)(I - r r^T/r^2)``. A negative eigenvalue of
    some D(k) means that the lattice is not a stable equilibrium under the
    hydrostatic load of still water: displacements of that shape grow
    exponentially whatever the time step. Units of h = 1; returns
    ``min_k lambda_min(D(k))`` (0 when stable, up to rounding). At h = 1.2 dp the
    square lattice gives -0.21 (alternate columns slide past each other) and the
    hexagonal lattice 0, which is why scenes start on a hexagonal lattice.
    """
    import numpy as np

    s = float(spacing_over_h)
    pts, phi = _pair_potential_hessian(s, arrangement)
    k = np.linspace(-1.3 * math.pi / s, 1.3 * math.pi / s, samples)  # covers the hexagonal zone too
    kx, kz = np.meshgrid(k, k)
    phase = 1.0 - np.cos(kx.ravel()[:, None] * pts[:, 0] + kz.ravel()[:, None] * pts[:, 1])  # [nk, m]
    D = np.einsum("km,mab->kab", phase, phi)
    return float(np.linalg.eigvalsh(D)[:, 0].min())


def lattice_shear_modulus(spacing_over_h: float, arrangement: str = "hexagonal") -> float:
    """``G / P``: the shear modulus that a uniform pressure P gives the undisturbed lattice, per unit P.

    The long-wave limit of :func:`lattice_pressure_stiffness`: for a
    displacement ``u`` across a wave vector ``k`` along x, ``D(k) ~ (k^2 / 2)
    sum_j X_j^2 Phi(R_j)``, so the symmetric pressure gradient accelerates the
    particles by ``-(G / rho) k^2 u`` with ``G / P = dp^2 sum_j X_j^2
    Phi_zz(R_j)``, as if the water were an elastic solid whose shear modulus is
    this fraction of the local pressure (hexagonal lattice: 0.059 at h = 1.2 dp,
    0.011 at 1.4 dp, negative below about 1.12 dp and from 1.45 to 1.6 dp; the hexagonal lattice is
    isotropic, so the direction of k does not matter). In a wave started from
    the undisturbed lattice the hydrostatic pressure then adds the elastic
    energy of the strain to the gravity restoring force: for the potential flow
    of a linear wave over a flat bed, ``E_el / E_grav = 2 G / P`` whatever the
    wavenumber and depth, so the frequency is ``sqrt(1 + 2 G / P)`` times the
    linear one until the strain is large enough for particles to change
    neighbours: +6.0 % at h = 1.2 dp, with the corrector's division by
    :func:`lattice_gradient_factor` (0.963), which scales G by the same 1/0.963.
    A dimensionless number (units of h = 1).
    """
    s = float(spacing_over_h)
    pts, phi = _pair_potential_hessian(s, arrangement)
    return float(s**2 * (pts[:, 0] ** 2 * phi[:, 1, 1]).sum())
