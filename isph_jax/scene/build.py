"""Particle generation for the built-in scene families (numpy only).

A builder turns a validated :class:`~isph_jax.scene.schema.Scene` into a
:class:`Layout`: initial positions, velocities, pressures and kinds of every
particle, the nearest-wall index of each dummy, and the domain the particles
may occupy.

Every particle of a scene sits on one lattice (:func:`lattice_fill`,
hexagonal by default, particle area dp^2): the fluid is the part of it inside
the container, the solid boundary the part behind the solid surface, within
``2h + dp`` of it (PHYSICS.md section 1): wall particles (unknowns of the
PPE) within dp of the surface, dummy particles behind them. Fluid and
boundary particles therefore meet without gaps or overlaps along straight
and sloping walls alike. Lengths are snapped to whole lattice spacings.

Why hexagonal and not the square lattice of PHYSICS.md section 1: under the
hydrostatic load of still water a square lattice is not a stable equilibrium
of the symmetric pressure gradient with the Wendland kernel at h = 1.2 dp
(alternate columns slide past each other and grow exponentially; see
:func:`isph_jax.kernels.lattice_pressure_stiffness`), while the hexagonal
lattice is. ``numerics.lattice = "square"`` keeps the square start.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .. import sloshing, wavemaker
from ..runup import Beach
from ..state import Kind
from .schema import smoothing_length


@dataclass(frozen=True)
class PorousRegion:
    """The porous medium of a scene (host arrays).

    polygons: outlines ``[m, 2]`` of the porous regions; particles ``[k, 2]``:
    the porous particles (PHYSICS.md section 1), on the lattice of spacing
    ``spacing = dp / sqrt(porosity)``, filling the regions; lattice: the column
    and row spacing ``(ax, az)`` of that lattice.
    """

    polygons: tuple[np.ndarray, ...]
    particles: np.ndarray
    spacing: float
    porosity: float
    lattice: tuple[float, float]


@dataclass(frozen=True)
class Layout:
    """Initial particles of a scene (host arrays).

    position/velocity ``[n, 2]``; pressure ``[n]``; kind ``[n]`` int8;
    mirror ``[n]`` int32 (nearest wall particle of each dummy, else itself);
    surface ``[n, 2]``: for boundary particles the nearest point of the solid
    surface (for fluid particles their own position); planes ``[n, 2, 2]``:
    for boundary particles the unit normals (into the water) of the one or two
    plane walls they lie behind, the second zero for one (see
    :func:`wall_planes`; zero for fluid particles);
    bounds ``((xmin, xmax), (zmin, zmax))`` of the domain; periodic_length in x
    or None; built: the scene lengths as realised on the lattice; paddle
    ``[n]`` bool or None: the boundary particles of the piston wavemaker;
    paddle_cover ``[n]`` or None: for each fixed boundary particle under the
    flat bed in front of the paddle's rest position, the paddle travel X [m]
    at which the paddle's face passes over it (inf for every other particle):
    from then on it lies in the block behind the corner between the paddle
    and the bed, behind both walls (see :func:`wall_planes`);
    beach: the plane beach on which runup is measured, or None; still_depth:
    the still-water depth of a flume [m], or None; porous: the porous medium
    (its outline and porous particles), or None.
    """

    position: np.ndarray
    velocity: np.ndarray
    pressure: np.ndarray
    kind: np.ndarray
    mirror: np.ndarray
    surface: np.ndarray
    planes: np.ndarray
    bounds: tuple[tuple[float, float], tuple[float, float]]
    periodic_length: float | None = None
    built: dict | None = None
    """The geometry as built (lengths snapped to the lattice), e.g. ``{"water_depth": 0.2047}``."""
    paddle: np.ndarray | None = None
    paddle_cover: np.ndarray | None = None
    beach: Beach | None = None
    still_depth: float | None = None
    porous: PorousRegion | None = None
    relax: tuple[np.ndarray, np.ndarray] | None = None
    """``(movable, interior)`` ``[n]`` bool: the particles the initial relaxation at lattice
    seams (porous interfaces, slopes) moves, and those whose support lies inside the water (see
    :func:`isph_jax.physics.porosity.relax_interfaces`); None: no relaxation."""
    lid: tuple[np.ndarray, np.ndarray] | None = None
    """``(points [m, 2], pressure [m])``: the particle arrangement continued above the
    water's surface, with the hydrostatic pressure continued (negative), so that the
    relaxation sees full supports up to the surface; not particles of the run."""

    def __post_init__(self):
        n = len(self.kind)
        per_particle = ("position", "velocity", "pressure", "mirror", "surface", "planes", "paddle", "paddle_cover")
        for name in per_particle:
            value = getattr(self, name)
            if value is not None and len(value) != n:
                raise ValueError(f"Layout.{name} has {len(value)} rows for {n} particles")

    def with_fluid(self, points: np.ndarray, pressure: np.ndarray) -> Layout:
        """This layout with fluid particles at rest added at ``points`` ``[m, 2]`` (pressures ``[m]``).

        They go after the other fluid particles (the boundary's indices, and
        the dummies' mirrors, shift by m); in :attr:`relax` they are movable and interior.
        """
        m, nf = len(points), self.n_fluid
        if m == 0:
            return self

        def insert(a, value):
            return np.concatenate([a[:nf], np.asarray(value, a.dtype), a[nf:]])

        mirror = np.where(self.mirror >= nf, self.mirror + m, self.mirror)
        return dataclasses.replace(
            self,
            position=insert(self.position, points),
            velocity=insert(self.velocity, np.zeros((m, 2))),
            pressure=insert(self.pressure, pressure),
            kind=insert(self.kind, np.full(m, Kind.FLUID)),
            mirror=insert(mirror, np.arange(nf, nf + m)),
            surface=insert(self.surface, points),
            planes=insert(self.planes, np.zeros((m, 2, 2))),
            paddle=None if self.paddle is None else insert(self.paddle, np.zeros(m, bool)),
            paddle_cover=None if self.paddle_cover is None else insert(self.paddle_cover, np.full(m, np.inf)),
            relax=None if self.relax is None else tuple(insert(mask, np.ones(m, bool)) for mask in self.relax),
        )

    @property
    def n_fluid(self) -> int:
        return int(np.sum(self.kind == Kind.FLUID))

    @property
    def n_boundary(self) -> int:
        return int(np.sum((self.kind == Kind.WALL) | (self.kind == Kind.DUMMY)))


def lattice_spacing(dp: float, arrangement: str) -> tuple[float, float]:
    """Column and row spacing ``(ax, az)`` of a lattice of particle area ``ax * az = dp^2``.

    ``square``: ``(dp, dp)``. ``hexagonal``: nearest neighbours ``ax =
    dp sqrt(2/sqrt(3)) = 1.0746 dp`` apart, rows ``az = sqrt(3)/2 ax = 0.9306 dp``
    apart, alternate rows shifted by ``ax/2``.
    """
    if arrangement == "square":
        return dp, dp
    ax = dp * math.sqrt(2.0 / math.sqrt(3.0))
    return ax, dp * dp / ax


def lattice_fill(
    xmin: float, xmax: float, zmin: float, zmax: float, dp: float, arrangement: str, spacing=None
) -> np.ndarray:
    """Points of the scene lattice inside ``[xmin, xmax] x [zmin, zmax]``, ``[n, 2]``.

    One lattice anchored at the origin serves every particle kind, so that
    fluid, wall and dummy particles continue each other without gaps or
    overlaps along horizontal and vertical boundaries (along a slope it is
    turned, see :func:`container`). Rows sit at
    ``z = (k + 1/2) az``; hexagonal rows alternate between column offsets
    ``ax/4`` and ``3 ax/4``, so that a boundary at x = 0 or at any whole
    multiple of ``ax`` sees the same arrangement on both sides. ``spacing``
    ``(ax, az)`` overrides :func:`lattice_spacing` (see :func:`fitted_spacing`).
    """
    ax, az = spacing or lattice_spacing(dp, arrangement)
    k = np.arange(math.floor(zmin / az) - 1, math.ceil(zmax / az) + 1)
    i = np.arange(math.floor(xmin / ax) - 1, math.ceil(xmax / ax) + 1)
    K, I = np.meshgrid(k, i, indexing="ij")
    off = 0.5 if arrangement == "square" else np.where(K % 2 == 0, 0.25, 0.75)
    x, z = (I + off) * ax, (K + 0.5) * az
    pts = np.stack([x.ravel(), z.ravel()], axis=1)
    keep = (pts[:, 0] >= xmin) & (pts[:, 0] <= xmax) & (pts[:, 1] >= zmin) & (pts[:, 1] <= zmax)
    return pts[keep]


def fitted_spacing(dp: float, arrangement: str, depth: float) -> tuple[float, float]:
    """Lattice spacing with a whole number of rows in ``depth``, particle area still dp^2.

    The row spacing is stretched by at most half a row over the depth (3 % at
    16 rows) so that the still-water level is the scene's, not the nearest
    row: runup is measured from it.
    """
    az = lattice_spacing(dp, arrangement)[1]
    az = depth / max(1, round(depth / az))
    return dp * dp / az, az


def snap(length: float, spacing: float) -> float:
    """``length`` rounded to a whole number (at least 1) of ``spacing``."""
    return max(1, round(length / spacing)) * spacing


def _segment_projections(points: np.ndarray, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point ``[m, s, 2]`` of each of the s segments of the polyline through ``vertices`` to each point,
    and the distance ``[m, s]``."""
    near = []
    for a, b in itertools.pairwise(vertices):
        ab = b - a
        t = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
        near.append(a + t[:, None] * ab)
    near = np.stack(near, axis=1)
    return near, np.linalg.norm(points[:, None, :] - near, axis=-1)


def nearest_on_polyline(points: np.ndarray, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point of the polyline through ``vertices`` ``[m, 2]`` to each point, and the distance."""
    near, dist = _segment_projections(points, vertices)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(points))
    return near[rows, best], dist[rows, best]


def inside_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule: which points lie inside the closed polygon ``[m, 2]``."""
    x, z = points[:, 0], points[:, 1]
    inside = np.zeros(len(points), bool)
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
        crosses = (a[1] > z) != (b[1] > z)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[0] + (z - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
        inside ^= crosses & (x < x_cross)
    return inside


def wall_planes(points: np.ndarray, vertices: np.ndarray, dp: float, reach: float) -> np.ndarray:
    """``[m, 2, 2]``: the unit normals (into the water) of the walls of the polyline nearest to each point.

    A point behind the middle of a wall has that wall's normal and a zero
    second one. A point in the block behind a right-angled corner of the
    water (a tank's bottom corners), whose nearest point of the polyline is
    the vertex, lies behind both walls meeting there and gets both normals.
    The solid there is the union of the two walls' half planes, which
    :func:`isph_jax.pressure.off_plane_part` uses (see there). The polyline
    runs as in :func:`container`, the water on its left.

    Points within ``reach`` of either end of a sloping segment (a slope's toe,
    its top) get no planes. There the scene lattice and the lattice turned
    along the slope meet (:func:`slope_lattice`), the boundary is not one lattice
    of plane walls, and ``off_plane_part`` leaves the rows that see these
    particles alone. Measured on the steep slope's toe (water at rest,
    dp = 0.02 m, acceleration from the 1st to the 40th step, fluid within
    0.1 m of the toe): up to 4.9 m/s^2 (RMS 1.31) with the nearest walls'
    normals as above, 8.0 (2.74) with the normals of every wall's half plane
    a point lies in (inclusion and exclusion, exact in the continuum but not
    on two lattices), 0.75 (0.45) without planes here, against 0.18 (0.10)
    over the flat bed; fading the planes out over 0.1 - 0.2 m instead gave
    5.8 - 2.1 m/s^2 where the fade is, since the sum along a wall of a
    weighted lattice is the weight's gradient. Running 1 s from rest
    (dp = 0.01 m, with the rows of :func:`slope_lattice`) the water within 0.15 m
    of the toe then stays below 0.1 m/s (0.03 - 0.09 m/s after 0.1 s),
    against 0.34 - 0.78 m/s before.
    """
    _, dist = _segment_projections(points, vertices)
    normal = np.array([-_segment_frame(a, b)[2] for a, b in itertools.pairwise(vertices)])
    nearest = dist <= dist.min(axis=1, keepdims=True) + 1e-6 * dp
    # The first two nearest segments of each point, in polyline order; a zero normal where only one is.
    first = np.argsort(~nearest, axis=1, kind="stable")[:, :2]
    planes = np.zeros((len(points), 2, 2))
    planes[:, : first.shape[1]] = normal[first] * np.take_along_axis(nearest, first, axis=1)[..., None]
    for a, b in itertools.pairwise(vertices):
        if is_sloping(a, b, dp):
            for end in (a, b):
                planes[np.linalg.norm(points - end, axis=1) < reach] = 0.0
    return planes


def boundary_band(h: float, dp: float) -> float:
    """Depth of wall + dummy particles behind a solid surface.

    ``2h + dp``: a fluid particle touching the wall sees a full support, and so
    does a wall particle (within dp of the surface), whose summation density
    then tells whether it is under water (free-surface test, section 6).
    """
    return 2.0 * h + dp


def container(vertices: np.ndarray, dp: float, h: float, arrangement: str, spacing=None):
    """Lattice points of a container whose solid surface is the polyline ``vertices``.

    The polyline runs from the top of the left wall down, along the bed and up
    the right wall (``vertices[0]`` and ``vertices[-1]`` at the top of the
    walls); the water side is the polygon it closes. Returns ``(inside, walls,
    layer, nearest, planes)``: lattice points inside the container, the boundary
    particles (outside, within :func:`boundary_band` of the surface, not above
    the walls), their layer (0 = wall: within dp of the surface; 1 = dummy),
    the nearest point of the surface to each and their :func:`wall_planes`.

    Along horizontal and vertical walls the scene lattice continues across the
    surface. Along a sloping wall it would cut the surface into a staircase
    (on a 1:20 slope at dp = 0.02 m a riser of one row every 0.37 m, as high as
    the swash tongue is thick), so there the lattice is turned to follow the
    slope (:func:`slope_lattice`) within the boundary band on either side.
    """
    band = boundary_band(h, dp)
    ax, az = spacing or lattice_spacing(dp, arrangement)
    top = max(vertices[0, 1], vertices[-1, 1])
    lo, hi = vertices.min(axis=0) - band, vertices.max(axis=0) + band
    pts = lattice_fill(lo[0], hi[0], lo[1], top, dp, arrangement, (ax, az))
    cover = turned_reach(h, dp, az)
    turned = []
    for i, (a, b) in enumerate(itertools.pairwise(vertices)):
        if not is_sloping(a, b, dp):
            continue
        if i == 0 or not rises_from_bed(vertices[i - 1], a, b, az):
            raise ValueError(f"a sloping wall must rise from a horizontal bed (segment {a} -> {b})")
        # The rows within the band continue the bed's rows through the toe; of those
        # rows the scene lattice keeps only the part before the corner.
        rows, row_z, row_end = slope_lattice(a, b, cover, arrangement, (ax, az))
        row = np.abs(pts[:, 1, None] - row_z[None, :]) < 0.25 * az
        in_row = row.any(axis=1)
        end = np.where(in_row, row_end[np.argmax(row, axis=1)], np.inf)
        ahead = in_row & (pts[:, 0] >= end - 1e-9 * dp) & (pts[:, 0] < b[0] + cover)
        pts = pts[~(ahead | (beside_segment(pts, a, b, cover) & ~in_row))]
        turned.append(rows)
    if turned:
        # Where the turned and the scene lattice meet (the edge of the band, a slope's
        # top) a scene point too close to a turned one goes.
        extra = np.concatenate(turned)
        closest = np.where(inside_polygon(pts, vertices), SEAM_DP, SEAM_SOLID_DP) * dp
        pts = pts[cKDTree(extra).query(pts)[0] >= closest]
        pts = np.concatenate([pts, extra[extra[:, 1] <= top]])
    inside = inside_polygon(pts, vertices)
    nearest, dist = nearest_on_polyline(pts, vertices)
    solid = ~inside & (dist < band)
    layer = np.where(dist[solid] < dp, 0, 1)
    return pts[inside], pts[solid], layer, nearest[solid], wall_planes(pts[solid], vertices, dp, band + 0.5 * dp)


def is_sloping(a: np.ndarray, b: np.ndarray, dp: float) -> bool:
    """Whether the segment a -> b is neither horizontal nor vertical."""
    return bool(np.all(np.abs(b - a) > 1e-9 * dp))


def sloping_segments(vertices: np.ndarray, dp: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The segments ``(a, b)`` of the polyline that are neither horizontal nor vertical."""
    return [(a, b) for a, b in itertools.pairwise(vertices) if is_sloping(a, b, dp)]


def rises_from_bed(before: np.ndarray, a: np.ndarray, b: np.ndarray, az: float) -> bool:
    """Whether a -> b is a slope rising from a horizontal bed ``before -> a`` (water above, left to right)
    at the height of a boundary between two lattice rows (z = k az), as at a flume's toe."""
    rows = a[1] / az
    return bool(
        abs(before[1] - a[1]) <= 1e-9 * az
        and before[0] < a[0]
        and b[0] > a[0]
        and b[1] > a[1]
        and abs(rows - round(rows)) < 1e-6
    )


def slope_lattice(a: np.ndarray, b: np.ndarray, band: float, arrangement: str, spacing):
    """The scene lattice turned to follow a slope a -> b that rises from a horizontal bed at its toe ``a``.

    Rows parallel to the slope at ``d = (k + 1/2) az`` on either side of it,
    ``band / az`` of them, points ``ax`` apart along each: the arrangement of
    the rows along a horizontal bed, so that a particle beside the slope sees
    the support it would see beside the bed. Each row continues the bed's
    row at the same distance ``d`` through the corner, in the bed row's
    phase: under the bed (the solid side, where the two walls' offset lines
    part) the row follows the arc of
    radius d around the toe between the bed's and the slope's normals; above
    it (the water side, where they cross) the row turns at the crossing, ``d
    tan(theta / 2)`` before the toe along the bed and after it along the slope
    (theta the slope angle). The wall row, and each dummy row behind it, is
    then evenly spaced from the bed onto the slope: no gap or overlap at the
    toe, whose solid wedge is otherwise left with a hole where the two
    lattices meet (measured at dp = 0.01 m on the steep slope: 1.66 ax
    between the wall particles at the toe, and the fluid relaxed into it).

    Returns ``(points [m, 2], row_z [r], row_end [r])``: the turned points and,
    for each of the r rows, the height of the bed's row it continues and the
    x from which that row's scene-lattice points are replaced.
    """
    ax, az = spacing
    length, t, n = _segment_frame(a, b)
    theta = math.atan2(t[1], t[0])
    rows = round(band / az)
    points, row_z, row_end = [], [], []
    for k in range(-rows, rows):
        d = (k + 0.5) * az  # > 0 behind the wall (solid side)
        z = a[1] - d
        lattice_row = round(z / az - 0.5)
        off = 0.5 if arrangement == "square" else (0.25 if lattice_row % 2 == 0 else 0.75)
        x_end = a[0] if d > 0 else a[0] + d * math.tan(0.5 * theta)
        last = (math.ceil(x_end / ax - off - 1e-9) - 1 + off) * ax  # the bed row's last point before x_end
        turn = abs(d) * theta if d > 0 else 0.0
        u = (last - x_end) + ax * np.arange(1, math.ceil((length + turn) / ax) + 2)
        on_arc = u < turn
        phi = u[on_arc] / d
        arc = a + d * np.stack([np.sin(phi), -np.cos(phi)], axis=1)
        s = u[~on_arc] - turn if d > 0 else u - d * math.tan(0.5 * theta)
        s = s[s < length]
        points += [arc, a + s[:, None] * t + d * n]
        row_z.append(z)
        row_end.append(x_end)
    return np.concatenate(points), np.array(row_z), np.array(row_end)


def turned_reach(h: float, dp: float, az: float) -> float:
    """How far [m] the lattice turned along a slope reaches on either side of it: whole rows covering the band."""
    return math.ceil(boundary_band(h, dp) / az) * az


def _segment_frame(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Length, unit tangent and unit normal towards the solid side (right of a -> b, see :func:`container`)."""
    length = float(np.linalg.norm(b - a))
    t = (b - a) / length
    return length, t, np.array([t[1], -t[0]])


def beside_segment(points: np.ndarray, a: np.ndarray, b: np.ndarray, band: float) -> np.ndarray:
    """``[n]`` bool: which ``points`` lie within ``band`` of the line through a and b, over the segment (not past its ends)."""
    length, t, n = _segment_frame(a, b)
    rel = points - a
    along = rel @ t
    return (along >= 0.0) & (along < length) & (np.abs(rel @ n) < band)


def near_regions(points: np.ndarray, polygons, tol: float) -> np.ndarray:
    """``[n]`` bool: points inside any of the closed ``polygons`` or within ``tol`` of one."""
    hit = np.zeros(len(points), bool)
    for poly in polygons:
        closed = np.vstack([poly, poly[:1]])
        hit |= inside_polygon(points, poly) | (nearest_on_polyline(points, closed)[1] <= tol)
    return hit


SEAM_DP = 0.5
"""Closest approach [dp] of a scene-lattice fluid point to the lattice turned along a slope
(:func:`container`); the initial relaxation then evens the seam out (measured at dp = 0.02 m:
kernel sums of the fluid within 1.2 % of a full lattice, against up to 25 % as built)."""
SEAM_SOLID_DP = 0.75
"""The same for boundary points, which do not move (the edge of the band, a slope's top)."""
OVERLAP_DP = 0.8
"""Where the clear-water and porous lattices meet, a clear-lattice particle
closer than this many dp to a porous-lattice particle is dropped (the two
lattices are not commensurate, so some pairs start far closer than either
spacing)."""


def relax_masks(position: np.ndarray, kind: np.ndarray, depth: np.ndarray, outlines, h: float, slopes=(), reach=0.0):
    """``(movable, interior)`` for :attr:`Layout.relax`.

    Fluid more than 2h below its surface (``depth`` ``[n]`` [m]) is interior;
    interior fluid within 3h of one of the polylines ``outlines`` (closed) may
    move, and so may interior fluid within ``reach`` + 3h of one of the
    segments ``slopes`` (where the lattice turned along a slope meets the
    scene lattice, see :func:`container`).
    """
    interior = (kind == Kind.FLUID) & (depth > 2.0 * h)
    near = np.zeros(len(position), bool)
    for line in outlines:
        near |= nearest_on_polyline(position, np.vstack([line, line[:1]]))[1] < 3.0 * h
    for a, b in slopes:
        near |= nearest_on_polyline(position, np.array([a, b]))[1] < reach + 3.0 * h
    return interior & near, interior


def porous_container(vertices: np.ndarray, polygons, dp: float, h: float, porosity: float, arrangement: str, depth):
    """Like :func:`container`, with the water in porous regions on its own lattice; also returns the medium.

    Clear water and every solid boundary sit on the lattice of spacing dp,
    the water in the porous regions (``polygons``) on the lattice of spacing
    ``s = dp / sqrt(porosity)`` (PHYSICS.md section 1), both fitted to
    ``depth``; a clear-lattice particle closer than :data:`OVERLAP_DP` dp to a
    porous-lattice one is dropped. Every particle has the mass ``rho_w dp^2``,
    so a particle's area is ``dp^2 / Nw`` in the medium. The porous particles
    are the porous lattice inside the regions (wet or dry). The solid boundary
    stays on one lattice (no gaps where it passes under the medium) and counts
    as clear (Nw = 1, see :func:`isph_jax.physics.porosity.local_medium`):
    water in the medium within about h of a wall therefore sees a porosity
    between Nw and 1, consistently with the mixture of wall and porous-lattice
    particles in its support. Returns ``(inside, walls, layer, nearest,
    planes, PorousRegion)``.
    """
    s = dp / math.sqrt(porosity)
    clear, coarse = fitted_spacing(dp, arrangement, depth), fitted_spacing(s, arrangement, depth)
    in_c, walls, layer, nearest, planes = container(vertices, dp, h, arrangement, clear)
    in_p = container(vertices, s, h, arrangement, coarse)[0]
    fluid_p = in_p[near_regions(in_p, polygons, 0.0)]
    fluid_c = in_c[~near_regions(in_c, polygons, 0.0)]
    if len(fluid_c) and len(fluid_p):
        fluid_c = fluid_c[cKDTree(fluid_p).query(fluid_c)[0] >= OVERLAP_DP * dp]
    region = PorousRegion(tuple(np.asarray(p, float) for p in polygons), fluid_p, s, porosity, coarse)
    return np.concatenate([fluid_c, fluid_p]), walls, layer, nearest, planes, region


def assemble(
    fluid,
    walls,
    layer,
    surface,
    bounds,
    fluid_pressure=None,
    wall_pressure=None,
    periodic_length=None,
    body=None,
    planes=None,
) -> Layout:
    """Fluid first, then boundary particles; dummies mirror their nearest wall particle of the same body.

    ``surface`` ``[nb, 2]``: nearest point of the solid surface to each boundary
    particle; ``planes`` ``[nb, 2, 2]``: their :func:`wall_planes`, or None
    for plane walls only (the normal towards ``surface``); ``body`` ``[nb]`` int or None: which rigid body each boundary
    particle belongs to (the paddle moves against the bed).
    """
    nf, nb = len(fluid), len(walls)
    kind = np.concatenate([np.full(nf, Kind.FLUID), np.where(layer == 0, Kind.WALL, Kind.DUMMY)]).astype(np.int8)
    position = np.concatenate([fluid, walls]).astype(np.float64)
    mirror = np.arange(nf + nb, dtype=np.int32)
    wall_idx = np.flatnonzero(kind == Kind.WALL)
    dummy_idx = np.flatnonzero(kind == Kind.DUMMY)
    body_of = np.concatenate([np.full(nf, -1), np.zeros(nb, int) if body is None else np.asarray(body)])
    for b in np.unique(body_of[nf:]):
        walls_b = wall_idx[body_of[wall_idx] == b]
        dummies_b = dummy_idx[body_of[dummy_idx] == b]
        if len(dummies_b) and len(walls_b):
            _, nearest = cKDTree(position[walls_b]).query(position[dummies_b])
            mirror[dummies_b] = walls_b[nearest]
    if planes is None:
        offset = surface - walls
        planes = np.zeros((nb, 2, 2))
        planes[:, 0] = offset / np.linalg.norm(offset, axis=1, keepdims=True)
    pressure = np.zeros(nf + nb)
    if fluid_pressure is not None:
        pressure[:nf] = fluid_pressure
    if wall_pressure is not None:
        pressure[nf:] = wall_pressure
    return Layout(
        position=position,
        velocity=np.zeros_like(position),
        pressure=pressure,
        kind=kind,
        mirror=mirror,
        surface=np.concatenate([fluid, surface]).astype(np.float64),
        planes=np.concatenate([np.zeros((nf, 2, 2)), planes]),
        bounds=bounds,
        periodic_length=periodic_length,
    )


def hydrostatic(z: np.ndarray, surface: float, density: float, g: float) -> np.ndarray:
    """``rho g (surface - z)`` clipped at zero [Pa]."""
    return np.maximum(density * g * (surface - z), 0.0)


def _tank_scene(scene, column_width: float, column_height: float, tank_length: float, tank_height: float) -> Layout:
    n = scene.numerics
    dp, h, arrangement = n.dp, smoothing_length(scene), n.lattice
    spacing = fitted_spacing(dp, arrangement, column_height)
    ax, az = spacing
    length = snap(tank_length, ax)
    width, surface = min(snap(column_width, ax), length), column_height
    height = max(snap(tank_height, az), surface)
    vertices = np.array([[0.0, height], [0.0, 0.0], [length, 0.0], [length, height]])
    inside, walls, layer, nearest, planes = container(vertices, dp, h, arrangement, spacing)
    fluid = inside[(inside[:, 0] < width) & (inside[:, 1] < surface)]
    g = abs(scene.physics.gravity[1])
    rho = scene.physics.density
    # Walls beside the column start hydrostatic, the others at zero.
    wall_p = np.where(walls[:, 0] < width + dp, hydrostatic(walls[:, 1], surface, rho, g), 0.0)
    band = boundary_band(h, dp)
    bounds = ((-band - h, length + band + h), (-band - h, 1.5 * height + band))
    fluid_p = hydrostatic(fluid[:, 1], surface, rho, g)
    layout = assemble(fluid, walls, layer, nearest, bounds, fluid_p, wall_p, planes=planes)
    built = {"tank_length": length, "tank_height": height, "column_width": width, "column_height": surface}
    return dataclasses.replace(layout, built=built)


def build_still_water(scene) -> Layout:
    """A rectangular tank of water at rest, hydrostatic initial pressure."""
    g = scene.geometry
    layout = _tank_scene(scene, g.tank_length, g.water_depth, g.tank_length, g.tank_height)
    built = {k: v for k, v in layout.built.items() if not k.startswith("column")}
    return dataclasses.replace(layout, built=built | {"water_depth": g.water_depth})


def build_sloshing_tank(scene) -> Layout:
    """Still water in a closed tank moving with the first sloshing mode's linear potential flow (:mod:`isph_jax.sloshing`)."""
    layout = build_still_water(scene)
    g = scene.geometry
    length, depth = layout.built["tank_length"], g.water_depth
    fluid = layout.kind == Kind.FLUID
    velocity = np.zeros_like(layout.position)
    velocity[fluid] = sloshing.initial_velocity(
        layout.position[fluid], length, depth, g.amplitude, abs(scene.physics.gravity[1])
    )
    built = layout.built | {"amplitude": g.amplitude}
    return dataclasses.replace(layout, velocity=velocity, built=built)


def build_dam_break(scene) -> Layout:
    """A column of water at rest against the left wall of a dry tank."""
    g = scene.geometry
    return _tank_scene(scene, g.column_width, g.column_height, g.tank_length, g.tank_height)


def build_poiseuille(scene) -> Layout:
    """A channel between plane walls at z = 0 and z = H, periodic in x, fluid at rest."""
    g = scene.geometry
    n = scene.numerics
    dp, h, arrangement = n.dp, smoothing_length(scene), n.lattice
    spacing = fitted_spacing(dp, arrangement, g.channel_height)
    ax = spacing[0]
    length = snap(g.channel_length, ax)
    height = g.channel_height
    band = boundary_band(h, dp)
    pts = lattice_fill(0.0, length - 1e-9 * ax, -band, height + band, dp, arrangement, spacing)
    z = pts[:, 1]
    fluid = pts[(z > 0) & (z < height)]
    solid = (z < 0) | (z > height)
    walls = pts[solid]
    wz = walls[:, 1]
    depth = np.where(wz < 0, -wz, wz - height)
    layer = np.where(depth < dp, 0, 1)
    nearest = np.stack([walls[:, 0], np.where(wz < 0, 0.0, height)], axis=1)
    bounds = ((0.0, length), (-band - h, height + band + h))
    layout = assemble(fluid, walls, layer, nearest, bounds, periodic_length=length)
    return dataclasses.replace(layout, built={"channel_length": length, "channel_height": height})


def _porous_tank(scene) -> Layout:
    """A tank with a rectangular porous block on its bed; still water, or a dam-break column before the block."""
    g, n = scene.geometry, scene.numerics
    dp, h, arrangement = n.dp, smoothing_length(scene), n.lattice
    dam = "column_height" in g
    depth = g.column_height if dam else g.water_depth
    ax, az = fitted_spacing(dp, arrangement, depth)
    length = snap(g.tank_length, ax)
    height = max(snap(g.tank_height, az), depth)
    vertices = np.array([[0.0, height], [0.0, 0.0], [length, 0.0], [length, height]])
    x0, x1 = g.block_start, min(g.block_start + g.block_width, length)
    block = np.array([[x0, 0.0], [x1, 0.0], [x1, g.block_height], [x0, g.block_height]])
    inside, walls, layer, nearest, planes, region = porous_container(
        vertices, [block], dp, h, scene.porous.porosity, arrangement, depth
    )

    def level(x):
        return np.where(x < g.column_width, depth, g.downstream_depth) if dam else np.full(len(x), depth)

    fluid = inside[inside[:, 1] < level(inside[:, 0])]
    grav, rho = abs(scene.physics.gravity[1]), scene.physics.density
    band = boundary_band(h, dp)
    bounds = ((-band - h, length + band + h), (-band - h, 1.5 * height + band))
    layout = assemble(
        fluid,
        walls,
        layer,
        nearest,
        bounds,
        hydrostatic(fluid[:, 1], level(fluid[:, 0]), rho, grav),
        hydrostatic(walls[:, 1], level(np.clip(walls[:, 0], 0.0, length)), rho, grav),
        planes=planes,
    )
    built = {"tank_length": length, "tank_height": height, "block_start": x0, "block_width": x1 - x0}
    built |= {"column_width": g.column_width, "column_height": depth} if dam else {"water_depth": depth}
    below = np.concatenate([level(fluid[:, 0]) - fluid[:, 1], np.zeros(len(walls))])
    relax = relax_masks(layout.position, layout.kind, below, region.polygons, h)
    return dataclasses.replace(layout, built=built, porous=region, relax=relax)


def build_porous_channel(scene) -> Layout:
    """A channel between plane walls filled with a uniform porous medium, periodic in x, water at rest.

    The water sits on the porous lattice, the walls on the clear one (as in
    every scene, see :func:`porous_container`); the porous particles fill the
    channel and repeat one kernel support beyond both ends of the period, so
    the porosity is uniform across the periodic seam.
    """
    g, n = scene.geometry, scene.numerics
    nw = scene.porous.porosity
    dp, h, arrangement = n.dp, smoothing_length(scene), n.lattice
    s = dp / math.sqrt(nw)
    coarse = fitted_spacing(s, arrangement, g.channel_height)
    length = snap(g.channel_length, coarse[0])
    height = g.channel_height
    fluid = lattice_fill(0.0, length - 1e-9 * s, 0.0, height, s, arrangement, coarse)
    fluid = fluid[(fluid[:, 1] > 0) & (fluid[:, 1] < height)]
    # Clear-lattice walls with a whole number of columns in the period (particle area dp^2).
    ax = length / max(1, round(length / lattice_spacing(dp, arrangement)[0]))
    clear = (ax, dp * dp / ax)
    band = boundary_band(h, dp)
    pts = lattice_fill(0.0, length - 1e-9 * dp, -band, height + band, dp, arrangement, clear)
    z = pts[:, 1]
    walls = pts[(z < 0) | (z > height)]
    wz = walls[:, 1]
    depth = np.where(wz < 0, -wz, wz - height)
    nearest = np.stack([walls[:, 0], np.where(wz < 0, 0.0, height)], axis=1)
    bounds = ((0.0, length), (-band - h, height + band + h))
    layout = assemble(fluid, walls, np.where(depth < dp, 0, 1), nearest, bounds, periodic_length=length)
    markers = np.concatenate([fluid + np.array([k * length, 0.0]) for k in (-1, 0, 1)])
    markers = markers[(markers[:, 0] > -2.0 * h - s) & (markers[:, 0] < length + 2.0 * h + s)]
    outline = np.array([[0.0, 0.0], [length, 0.0], [length, height], [0.0, height]])
    region = PorousRegion((outline,), markers, s, nw, coarse)
    # Relax next to the walls only (the ends of the period are no interface).
    walls_line = np.array([[-length, 0.0], [2 * length, 0.0]]), np.array([[-length, height], [2 * length, height]])
    relax = relax_masks(layout.position, layout.kind, np.full(len(layout.kind), np.inf), walls_line, h)
    built = {"channel_length": length, "channel_height": height}
    return dataclasses.replace(layout, built=built, porous=region, relax=relax)


SPLASH_HEIGHT = 10.0
"""Height of the computational domain above a flume's walls, in still depths."""


def flume_extent(scene) -> tuple[float, float | None]:
    """``(x_left, crest_x)``: the left wall of a flume and, for a profile start, the crest at t = 0 [m].

    Paddle start: the paddle's rest position x = 0, no crest. Profile start:
    the crest at ``wave.crest_x`` (0 = auto: where the front has fallen to 1 %
    of H at the toe, or the tail length from x = 0 on a flat flume) and the
    wall ``wave.tail_length`` behind it (0 = auto: where the tail has fallen to 1 % of H).
    """
    g, w = scene.geometry, scene.wave
    if w.generation == "paddle":
        return 0.0, None
    h0 = g.still_depth
    H = w.height_ratio * h0
    extent = float(wavemaker.profile_extent(H, h0))
    tail = w.tail_length or extent
    if w.crest_x:
        crest = w.crest_x
    elif "slope_cot" in g:
        crest = g.flat_length - extent
    else:
        crest = tail
    return crest - tail, crest


def build_flume(scene) -> Layout:
    """A wave flume: flat bed, optional plane slope 1:s to the end, still water h0, paddle or profile start.

    The solid surface is one polyline (left wall, bed, slope, end wall); along
    the slope the lattice is turned to follow it (:func:`container`), and the
    seams where it meets the scene lattice are relaxed before the run
    (:attr:`Layout.relax`, with a :attr:`Layout.lid` over the water). With a paddle,
    the boundary particles behind the left wall above the bed form the paddle
    body (they slide over the bed's particles, which extend under them).
    With a profile start the fluid fills the lattice below ``h0 + eta(x)``
    with the first-order solitary velocity field and hydrostatic pressure
    under the local surface.
    """
    g, w, n = scene.geometry, scene.wave, scene.numerics
    dp, h, arrangement = n.dp, smoothing_length(scene), n.lattice
    h0 = g.still_depth
    H = w.height_ratio * h0
    grav = abs(scene.physics.gravity[1])
    rho = scene.physics.density
    spacing = fitted_spacing(dp, arrangement, h0)
    ax, az = spacing
    x_left, crest = flume_extent(scene)
    x_left = round(x_left / ax) * ax
    end = x_left + snap(g.flume_length - x_left, ax)
    polygons = []
    if "slope_cot" in g:
        toe, cot = g.flat_length, g.slope_cot
        z_end = (end - toe) / cot
        beach = Beach(toe_x=toe, slope_cot=cot, end_x=end, still_depth=h0)
        bed = [[toe, 0.0], [end, z_end]]
        if scene.porous:
            # The beach face is the top of the medium; a layer lies on a solid slope whose
            # toe is layer_offset further on, a permeable beach fills the whole triangle.
            solid_toe = toe + g.layer_offset if "layer_offset" in g else math.inf
            if solid_toe < end:
                bed = [[solid_toe, 0.0], [end, (end - solid_toe) / cot]]
                polygons = [np.array([[toe, 0.0], [end, z_end], bed[1], bed[0]])]
            else:
                bed = [[end, 0.0]]
                polygons = [np.array([[toe, 0.0], [end, z_end], [end, 0.0]])]
    else:
        z_end, beach, bed = 0.0, None, [[end, 0.0]]
    top = max(snap(2.0 * h0, az), z_end)
    vertices = [[x_left, top], [x_left, 0.0], *bed]
    if bed[-1][1] < top - 1e-9 * dp:
        vertices.append([end, top])
    vertices = np.array(vertices)
    if polygons:
        inside, walls, layer, nearest, planes, region = porous_container(
            vertices, polygons, dp, h, scene.porous.porosity, arrangement, h0
        )
    else:
        inside, walls, layer, nearest, planes = container(vertices, dp, h, arrangement, spacing)
        region = None

    def water_line(x, z):
        """Surface elevation and initial velocity ``[n, 2]`` at points (x, z)."""
        if crest is None:
            return np.full(len(x), h0), np.zeros((len(x), 2))
        eta, ux, uz = (np.asarray(a) for a in wavemaker.solitary_profile(x, z, crest, H, h0, grav))
        return h0 + eta, np.stack([ux, uz], axis=1)

    surface, u = water_line(inside[:, 0], inside[:, 1])
    keep = inside[:, 1] < surface
    fluid = inside[keep]
    fluid_p = hydrostatic(fluid[:, 1], surface[keep], rho, grav)
    wall_p = hydrostatic(walls[:, 1], water_line(walls[:, 0], np.zeros(len(walls)))[0], rho, grav)
    # The paddle body: boundary particles behind the left wall, above the bed.
    body = ((walls[:, 0] < x_left) & (walls[:, 1] > 0.0)).astype(int) if w.generation == "paddle" else None
    band = boundary_band(h, dp)
    # Room above the walls for splash: breaking waves throw droplets up at a few m/s (a
    # 6 m/s droplet rises 1.8 m = 9 h0 at h0 = 0.21 m); higher still stops the run (LEFT_DOMAIN).
    bounds = ((x_left - band - h, end + band + h), (-band - h, top + SPLASH_HEIGHT * h0))
    layout = assemble(fluid, walls, layer, nearest, bounds, fluid_p, wall_p, body=body, planes=planes)
    velocity = np.zeros_like(layout.position)
    velocity[: len(fluid)] = u[keep]
    paddle, cover = None, None
    if body is not None:
        paddle = np.concatenate([np.zeros(len(fluid), bool), body == 1])
        # The fixed particles under the bed that the paddle's face passes as it advances.
        under = (walls[:, 1] < 0.0) & (walls[:, 0] >= x_left)
        cover = np.concatenate([np.full(len(fluid), np.inf), np.where(under, walls[:, 0] - x_left, np.inf)])
    built = {"still_depth": h0, "flume_start": x_left, "flume_length": end, "flume_height": top}
    if beach is not None:
        built |= {"flat_length": beach.toe_x, "slope_cot": beach.slope_cot}
    if crest is not None:
        built["crest_x"] = crest
    if region is not None and "layer_offset" in g:
        built["layer_offset"] = g.layer_offset
    relax, lid = None, None
    slopes = sloping_segments(vertices, dp)
    if region is not None:
        below = np.concatenate([surface[keep] - fluid[:, 1], np.zeros(len(walls))])
        relax = relax_masks(layout.position, layout.kind, below, region.polygons, h, slopes, turned_reach(h, dp, az))
    elif slopes:
        # Over a solid slope the turned lattice meets the water's surface (near the shoreline):
        # the lid gives every fluid particle a full support, so all of it counts as interior.
        above = ~keep & (inside[:, 1] < surface + 2.0 * h + az)
        lid = (inside[above], rho * grav * (surface[above] - inside[above, 1]))
        below = np.where(layout.kind == Kind.FLUID, np.inf, 0.0)
        relax = relax_masks(layout.position, layout.kind, below, (), h, slopes, turned_reach(h, dp, az))
    return dataclasses.replace(
        layout,
        velocity=velocity,
        built=built,
        paddle=paddle,
        paddle_cover=cover,
        beach=beach,
        still_depth=h0,
        porous=region,
        relax=relax,
        lid=lid,
    )


BUILDERS = {
    "still-water": build_still_water,
    "sloshing-tank": build_sloshing_tank,
    "dam-break": build_dam_break,
    "poiseuille": build_poiseuille,
    "steep-solid": build_flume,
    "mild-solid": build_flume,
    "solitary-flat": build_flume,
    "steep-porous-beach": build_flume,
    "mild-porous-beach": build_flume,
    "steep-porous-layer": build_flume,
    "mild-porous-layer": build_flume,
    "porous-still-water": _porous_tank,
    "porous-dam-break": _porous_tank,
    "porous-channel": build_porous_channel,
}


def build_layout(scene) -> Layout:
    """The particles of ``scene`` (dispatch on its family)."""
    return BUILDERS[scene.family](scene)
