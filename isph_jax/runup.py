"""Runup and wave gauges measured on frames, and the reference runup laws (PHYSICS.md section 8).

Laws
----
Pure ``jax.numpy`` functions of ``eps = H / h0`` and ``cot phi``, vectorised
(broadcasting) and differentiable; each returns ``R / h0``.

- :func:`synolakis_nonbreaking`: Synolakis (1987), J. Fluid Mech. 185, the
  linear-theory runup of a non-breaking solitary wave on a plane beach,
  ``2.831 sqrt(cot phi) eps^(5/4)``; valid below the breaking threshold.
- :func:`synolakis_breaking`: Synolakis (1987), the fit to breaking waves on
  the 1:20 laboratory beach, ``1.109 eps^0.582``; valid for cot phi = 20 and
  eps above the threshold.
- :func:`breaking_threshold`: Synolakis (1987), a wave breaks on the slope
  when ``eps > 0.8183 (cot phi)^(-10/9)``.
- :func:`li_raichlen`: Li & Raichlen (2001), J. Fluid Mech. 456, the
  nonlinear correction ``+ 0.293 (cot phi)^(3/2) eps^(9/4)``; non-breaking.
- :func:`hughes_momentum_flux`, :func:`hughes_nonbreaking`,
  :func:`hughes_breaking`: Hughes (2004), Coastal Engineering 51, runup from
  the maximum depth-integrated momentum flux of the solitary wave;
  non-breaking ``1.82 (cot phi)^(1/5) F``, breaking ``(1.39 - 0.027 cot phi) sqrt(F)``
  (fitted for 1:30 <= slope <= 1:2.08 in the breaking case).
- :func:`permeable`: ``R = k1 Rs (Kp / h0^2)^k2`` with fitted k1, k2.

Measurement
-----------
The runup of a frame (:func:`runup_of_frame`) is the largest ``z - h0`` over
fluid particle centres within ``RUNUP_BAND_DP * dp`` of the beach face that
are part of the water body (at least ``MIN_FLUID_NEIGHBOURS`` other fluid
particles within the kernel support 2h, and connected to the largest group of
fluid particles through neighbours within 2h), so neither an isolated droplet
thrown up the slope nor a clump of them that collected on the face counts. The gauge elevation (:func:`gauge_elevations`) is
the height at which the kernel-interpolated fill fraction ``sum_j dp^2
W(r - r_j) / lattice_sum`` of all particles (fluid and boundary, so that the
bed counts as full) first falls below 1/2 going up from the bed at the gauge;
on an undisturbed lattice this is the water line itself (half a row above the
top particle centres), and droplets above the surface do not count.

The incident wave height (:func:`incident_windows`, :meth:`WaveProbes.summary`)
is the crest of a gauge's series before anything reflected from the beach toe
(or the flume's end wall) can reach it: the laws are written for the wave that
arrives, and the paddle's wave settles a few per cent below the H it was made
for, so a run reports the laws at that measured height too.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .kernels import wendland_c2
from .state import Kind

RUNUP_BAND_DP = 2.0
"""Width of the band over the beach face in which runup particles are sought, in dp (section 8)."""

MIN_FLUID_NEIGHBOURS = 3
"""Fluid neighbours (within 2h, self excluded) that make a particle part of the water body.
A one-particle-thick tongue along the slope keeps 4 (two either side), a droplet of up to 3 particles fewer."""

INCIDENT_CLEARANCE = 1.5
"""Distance, in units of the solitary wave's length scale 1/k, that a gauge must stand in front of
the toe (or the end wall) to read the incident crest alone: what the toe reflects of the wave's front
then adds at most ``sech^2(2 x 1.5) = 1 %`` of H at the gauge while the crest passes."""

# --------------------------------------------------------------------------
# Runup laws


def breaking_threshold(slope_cot):
    """Synolakis (1987): the smallest ``H/h0`` that breaks on a slope of ``cot phi``."""
    return 0.8183 * jnp.asarray(slope_cot, float) ** (-10.0 / 9.0)


def breaks(eps, slope_cot):
    """Whether a wave of ``H/h0 = eps`` breaks on the slope (Synolakis criterion)."""
    return jnp.asarray(eps) > breaking_threshold(slope_cot)


def synolakis_nonbreaking(eps, slope_cot):
    """``R/h0 = 2.831 sqrt(cot phi) eps^(5/4)`` (Synolakis 1987; non-breaking waves)."""
    return 2.831 * jnp.sqrt(slope_cot) * jnp.asarray(eps) ** 1.25


def synolakis_breaking(eps):
    """``R/h0 = 1.109 eps^0.582`` (Synolakis 1987; breaking waves on the 1:20 beach)."""
    return 1.109 * jnp.asarray(eps) ** 0.582


def li_raichlen(eps, slope_cot):
    """``R/h0 = 2.831 sqrt(cot phi) eps^(5/4) + 0.293 (cot phi)^(3/2) eps^(9/4)`` (Li & Raichlen 2001)."""
    eps = jnp.asarray(eps)
    return synolakis_nonbreaking(eps, slope_cot) + 0.293 * jnp.asarray(slope_cot) ** 1.5 * eps**2.25


def hughes_momentum_flux(eps):
    """Hughes (2004) maximum momentum flux parameter ``F = (M_F / rho g h0^2)_max`` of a solitary wave."""
    eps = jnp.asarray(eps)
    m = 0.98 * jnp.tanh(2.24 * eps) ** 0.44
    n = 0.69 * jnp.tanh(2.38 * eps)
    arg = 0.5 * m * (eps + 1.0)
    return 0.5 * (eps**2 + 2.0 * eps) + n**2 / (2.0 * m) * (eps + 1.0) * (jnp.tan(arg) + jnp.tan(arg) ** 3 / 3.0)


def hughes_nonbreaking(eps, slope_cot):
    """``R/h0 = 1.82 (cot phi)^(1/5) F`` (Hughes 2004; non-breaking)."""
    return 1.82 * jnp.asarray(slope_cot) ** 0.2 * hughes_momentum_flux(eps)


def hughes_breaking(eps, slope_cot):
    """``R/h0 = (1.39 - 0.027 cot phi) sqrt(F)`` (Hughes 2004; breaking)."""
    return (1.39 - 0.027 * jnp.asarray(slope_cot)) * jnp.sqrt(hughes_momentum_flux(eps))


def permeable(rs, kp, h0, k1, k2):
    """``R = k1 Rs (Kp / h0^2)^k2``: runup on a permeable beach from the solid-slope runup ``rs``."""
    return k1 * rs * (kp / h0**2) ** k2


LAW_NAMES = {
    "synolakis_nonbreaking": "Synolakis (1987), non-breaking",
    "li_raichlen": "Li & Raichlen (2001)",
    "hughes_nonbreaking": "Hughes (2004), non-breaking",
    "hughes_breaking": "Hughes (2004), breaking",
    "synolakis_breaking": "Synolakis (1987), breaking 1:20",
}
"""Readable names of the laws of :func:`law_predictions`, with their source."""


def law_predictions(eps: float, slope_cot: float) -> dict[str, float]:
    """``R/h0`` of every law that applies to the wave's regime, by name (for reports).

    Non-breaking: Synolakis, Li & Raichlen, Hughes non-breaking. Breaking:
    Hughes breaking, and Synolakis breaking where the slope is 1:20.
    """
    if bool(breaks(eps, slope_cot)):
        out = {"hughes_breaking": float(hughes_breaking(eps, slope_cot))}
        if abs(slope_cot - 20.0) < 1e-9:
            out["synolakis_breaking"] = float(synolakis_breaking(eps))
        return out
    return {
        "synolakis_nonbreaking": float(synolakis_nonbreaking(eps, slope_cot)),
        "li_raichlen": float(li_raichlen(eps, slope_cot)),
        "hughes_nonbreaking": float(hughes_nonbreaking(eps, slope_cot)),
    }


# --------------------------------------------------------------------------
# Measurement


class Beach(NamedTuple):
    """A plane beach: toe at ``(toe_x, 0)``, slope 1:``slope_cot`` up to ``end_x``; still depth ``still_depth``."""

    toe_x: float
    slope_cot: float
    end_x: float
    still_depth: float

    def bed(self, x):
        """Bed elevation [m] at ``x`` (flat bed at z = 0 before the toe)."""
        return np.clip((np.asarray(x) - self.toe_x) / self.slope_cot, 0.0, (self.end_x - self.toe_x) / self.slope_cot)

    def distance(self, position):
        """Signed distance [m] of points ``[n, 2]`` above the plane of the slope (along its normal)."""
        s = np.hypot(1.0, self.slope_cot)
        return (self.slope_cot * position[:, 1] - (position[:, 0] - self.toe_x)) / s


def water_body(position: np.ndarray, fluid: np.ndarray, radius: float, min_neighbours: int) -> np.ndarray:
    """``[n]`` bool: fluid particles of the water body.

    Those with at least ``min_neighbours`` other fluid particles within
    ``radius`` that belong to the largest group of fluid particles connected
    through neighbours within ``radius`` of each other: a clump of spray that
    has collected on the beach face, however dense, is not the water body.
    """
    out = np.zeros(len(position), bool)
    idx = np.flatnonzero(fluid)
    if len(idx):
        pairs = cKDTree(position[idx]).query_pairs(radius, output_type="ndarray")
        counts = np.bincount(pairs.ravel(), minlength=len(idx))
        links = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(idx), len(idx)))
        _, group = connected_components(links, directed=False)
        out[idx] = (group == np.argmax(np.bincount(group))) & (counts >= min_neighbours)
    return out


def runup_of_frame(position, fluid, beach: Beach, dp: float, h: float) -> tuple[float, int]:
    """``(z - h0, particle index)`` of the highest water-body particle on the beach face (section 8).

    Returns ``(nan, -1)`` when no fluid particle is on the beach face.
    """
    position = np.asarray(position)
    d = beach.distance(position)
    x = position[:, 0]
    on_face = np.asarray(fluid) & (x >= beach.toe_x) & (x <= beach.end_x) & (d <= RUNUP_BAND_DP * dp)
    candidates = on_face & water_body(position, np.asarray(fluid), 2.0 * h, MIN_FLUID_NEIGHBOURS)
    if not candidates.any():
        return float("nan"), -1
    z = np.where(candidates, position[:, 1], -np.inf)
    i = int(np.argmax(z))
    return float(z[i] - beach.still_depth), i


def gauge_elevations(
    position,
    x_gauges,
    bed,
    dp: float,
    h: float,
    lattice_sum: float,
    still_depth: float,
    z_top: float,
    fluid=None,
    medium=None,
) -> np.ndarray:
    """Surface elevation ``eta`` [m] above still water at each gauge (module docstring).

    position ``[n, 2]``: all particles (fluid and boundary); bed: callable
    giving the bed elevation at x; z_top: the highest elevation scanned (the
    scan also stops 2h above the highest particle of the gauge's column). A
    gauge whose bed is dry reads ``nan``. With a porous medium (``medium``: a
    :class:`~isph_jax.physics.porosity.HostMedium`, and ``fluid`` ``[n]``
    bool) each fluid particle counts with its apparent volume ``dp^2 / Nw_j``
    and the sum is normalised by the lattice sum at the local porosity, so the
    fill reads 1 in saturated medium as in clear water.
    """
    position = np.asarray(position, float)
    x_gauges = np.atleast_1d(np.asarray(x_gauges, float))
    volume = np.full(len(position), dp**2)
    if medium is not None:
        fluid = np.asarray(fluid, bool)
        volume[fluid] = dp**2 / medium.porosity(position[fluid])
    dz = dp / 20.0
    out = np.full(len(x_gauges), np.nan)
    for g, xg in enumerate(x_gauges):
        column = np.abs(position[:, 0] - xg) < 2.0 * h
        near, v = position[column], volume[column]
        z0 = float(bed(xg))
        if not len(near):
            continue
        zs = np.arange(z0, min(z_top, near[:, 1].max() + 2.0 * h) + dz, dz)
        d2 = (xg - near[None, :, 0]) ** 2 + (zs[:, None] - near[None, :, 1]) ** 2
        total = wendland_c2(d2, h, np) @ v
        if medium is None:
            fill = total / lattice_sum
        else:
            samples = np.stack([np.full_like(zs, xg), zs], axis=1)
            fill = total / medium.lattice_sum(medium.porosity(samples))
        below = np.flatnonzero(fill < 0.5)
        if len(below) == 0 or below[0] == 0:
            continue
        k = below[0]
        # Linear interpolation of the crossing between samples k-1 and k.
        z = zs[k - 1] + dz * (fill[k - 1] - 0.5) / (fill[k - 1] - fill[k])
        out[g] = z - still_depth
    return out


def crest_of(times, eta) -> tuple[float, float]:
    """``(time, height)`` of the largest sample of a series, refined by the parabola through it and
    its two neighbours (evenly sampled series; the sample itself at either end of the series)."""
    t, e = np.asarray(times, float), np.asarray(eta, float)
    i = int(np.nanargmax(e))
    if i == 0 or i == len(e) - 1 or not np.all(np.isfinite(e[i - 1 : i + 2])):
        return float(t[i]), float(e[i])
    y0, y1, y2 = e[i - 1 : i + 2]
    curvature = y0 - 2.0 * y1 + y2
    off = 0.5 * (y0 - y2) / curvature if curvature < 0 else 0.0
    return float(t[i] + off * (t[i + 1] - t[i])), float(y1 - 0.25 * (y0 - y2) * off)


def incident_windows(gauges, H, h0, g, reflector_x, crest_x=None) -> list[float | None]:
    """For each gauge x, the time [s] up to which it sees the incident solitary wave alone, or None.

    The crest, at celerity ``c = sqrt(g (h0 + H))``, passes x at ``t_a`` = the
    paddle's start delay + x / c (paddle start) or ``(x - crest_x) / c``
    (profile start, crest at ``crest_x`` at t = 0); the window ends at
    ``t_a + d / c``, when the crest is at the toe or end wall ``reflector_x``,
    d ahead. None where the gauge is less than ``INCIDENT_CLEARANCE / k`` in
    front of the reflector or behind the profile's starting crest.
    """
    from . import wavemaker

    k, c = float(wavemaker.wavenumber(H, h0)), float(wavemaker.celerity(H, h0, g))
    # Time at which the crest would pass x = 0.
    t0 = -crest_x / c if crest_x is not None else float(wavemaker.start_delay(H, h0, g))
    out: list[float | None] = []
    for x in gauges:
        d = reflector_x - x
        if d < INCIDENT_CLEARANCE / k or (crest_x is not None and x < crest_x):
            out.append(None)
        else:
            out.append(t0 + x / c + d / c)
    return out


class WaveProbes:
    """Runup and gauge series of one flume run, recorded frame by frame on the host.

    ``beach``: where runup is measured (None: no runup); ``gauges``: x of the
    wave gauges; ``bed``: bed elevation function; the other arguments (and the
    porous ``medium``, or None) as in :func:`gauge_elevations`;
    ``incident_until``: per gauge, the end of the time window in which it reads
    the incident wave alone, or None (:func:`incident_windows`; all None if omitted).
    """

    def __init__(
        self, beach: Beach | None, gauges, bed, dp, h, lattice_sum, still_depth, z_top, medium=None, incident_until=None
    ):
        self.beach, self.gauges, self.bed = beach, tuple(float(x) for x in gauges), bed
        self.incident_until = tuple(incident_until) if incident_until is not None else (None,) * len(self.gauges)
        self.medium = medium
        self.dp, self.h, self.lattice_sum = dp, h, lattice_sum
        self.still_depth, self.z_top = still_depth, z_top
        self.times: list[float] = []
        self.runup: list[float] = []
        self.runup_x: list[float] = []
        self.elevations: list[np.ndarray] = []

    def record(self, time: float, position, kind) -> None:
        """Measure one frame (``kind`` as in :class:`~isph_jax.state.Kind`)."""
        position = np.asarray(position)
        fluid = np.asarray(kind) == Kind.FLUID
        self.times.append(float(time))
        if self.beach is not None:
            r, i = runup_of_frame(position, fluid, self.beach, self.dp, self.h)
            self.runup.append(r)
            self.runup_x.append(float(position[i, 0]) if i >= 0 else float("nan"))
        if self.gauges:
            self.elevations.append(
                gauge_elevations(
                    position,
                    self.gauges,
                    self.bed,
                    self.dp,
                    self.h,
                    self.lattice_sum,
                    self.still_depth,
                    self.z_top,
                    fluid,
                    self.medium,
                )
            )

    def runup_rows(self) -> list[tuple[float, float]]:
        return list(zip(self.times, self.runup, strict=True))

    def gauge_header(self) -> list[str]:
        return ["time_s"] + [f"eta_m_at_x={x:g}" for x in self.gauges]

    def gauge_rows(self) -> list[list[float]]:
        return [[t, *e.tolist()] for t, e in zip(self.times, self.elevations, strict=True)]

    def summary(self) -> dict:
        """Maximum runup (and when), each gauge's maximum elevation (and when) and incident crest.

        A gauge with an incident window (``incident_until``) whose largest
        elevation in it is not at the window's end (the crest passed inside it)
        reports ``incident_eta_m`` and ``incident_time_s``; the one of them
        nearest the beach gives ``incident_height_m`` (at ``incident_gauge_x_m``)
        and, on a beach, ``laws_at_incident_height_over_h0``.

        ``runup_at_beach_end`` is true when the highest runup particle was within
        the runup band of the end of the beach face: the water reached the top of
        the modelled beach, so the true runup may be higher (lengthen the flume).
        """
        out: dict = {}
        if self.beach is not None and self.runup:
            r = np.asarray(self.runup)
            if np.all(np.isnan(r)):
                out |= {"runup_m": None, "runup_over_h0": None, "runup_time_s": None}
            else:
                i = int(np.nanargmax(r))
                out |= {
                    "runup_m": float(r[i]),
                    "runup_over_h0": float(r[i] / self.still_depth),
                    "runup_time_s": self.times[i],
                    "runup_at_beach_end": bool(self.runup_x[i] >= self.beach.end_x - RUNUP_BAND_DP * self.dp),
                }
        if self.gauges and self.elevations:
            e = np.asarray(self.elevations)
            gauges = []
            for k, x in enumerate(self.gauges):
                col = e[:, k]
                if np.all(np.isnan(col)):
                    gauges.append({"x_m": x, "eta_max_m": None, "time_s": None})
                    continue
                i = int(np.nanargmax(col))
                gauge = {"x_m": x, "eta_max_m": float(col[i]), "time_s": self.times[i]}
                gauges.append(gauge | self._incident_crest(col, self.incident_until[k]))
            out["gauges"] = gauges
            measured = [g for g in gauges if "incident_eta_m" in g]
            if measured:
                nearest = max(measured, key=lambda g: g["x_m"])
                H = nearest["incident_eta_m"]
                out |= {"incident_height_m": H, "incident_gauge_x_m": nearest["x_m"]}
                if self.beach is not None and H > 0:
                    out["laws_at_incident_height_over_h0"] = law_predictions(H / self.still_depth, self.beach.slope_cot)
        return out

    def _incident_crest(self, eta: np.ndarray, until: float | None) -> dict:
        if until is None:
            return {}
        t = np.asarray(self.times)
        window = (t <= until) & np.isfinite(eta)
        if window.sum() < 3 or int(np.argmax(np.where(window, eta, -np.inf))) == np.flatnonzero(window)[-1]:
            return {}
        time, height = crest_of(t[window], eta[window])
        return {"incident_eta_m": height, "incident_time_s": time}
