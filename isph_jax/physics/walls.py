"""No penetration of solid walls: the kinematic wall condition on fluid particles.

In the projection step the walls hold the water up through the pressure
they solve for: a wall row's source is the water's compression of it, and
the pressure gradient between the wall and the water pushes the water back.
A particle with too little water round it to build that pressure (a lone
drop left on a beach face by the backwash, flagged free surface and held at
P = 0) builds little of that pressure, and gravity pulls it into the wall lattice.
Seen on the steep slope (H/h0 = 0.25, dp = 0.01 m): such a drop closed in on
the nearest wall particle from 0.43 to 0.17 dp within 0.04 s, its support then
so full of wall particles that it read as interior water, and its PPE row
solved to 279 kPa and threw it out of the domain at 19 m/s. Placed at rest
dp/2 in front of the same beach face (dp = 0.02 m), a lone drop slides down
and sinks to 0.15 dp in front of it within 0.6 s; placed 0.2 dp in front, it
is 0.76 dp behind the face 0.6 s later (``tests/test_walls.py``).

:func:`wall_gap` measures each fluid particle's distance in front of the
solid surface from its boundary neighbours, and :func:`no_penetration` takes
away the part of its velocity, relative to the wall, that moves it further
in once it is closer than :data:`MIN_WALL_GAP` dp: the continuum's
``u . n = u_wall . n``, applied a tenth of a spacing in front of the surface.
Water at rest stands dp/2 in front of a bed (the wall particles sit dp/2
behind it) and 0.27 dp in front of a vertical wall in every other row of the
hexagonal lattice (those rows end a quarter of the row's spacing, 1.075 dp,
short of the wall), so the condition does not act at rest, and leaves the
play of the water against a wall to the pressure. Where the water does
cross that line the pressure has failed to hold it: without the condition,
water in the corner between the moving paddle and the bed came to 0.35 dp
behind the paddle's face (steep slope, H/h0 = 0.25, dp = 0.01 m, 2.6 - 3.4 s).
"""

from __future__ import annotations

import jax.numpy as jnp

from ..pairs import Pairs, gather

MIN_WALL_GAP = 0.1
"""Closest approach to the solid surface [dp] below which a fluid particle may not move further in."""


def surface_distance(pairs: Pairs, wall_normal, wall_depth) -> jnp.ndarray:
    """``(r_i - r_j) . n_j - d_j`` ``[n, c]`` [m]: how far particle i stands in front of the surface neighbour j lies behind.

    Boundary particle j lies ``d_j`` (``wall_depth``) behind a plane solid
    surface of unit normal ``n_j`` (``wall_normal``, pointing into the fluid).
    Meaningless (zero normal) for fluid neighbours and padding.
    """
    return jnp.sum(pairs.dx * gather(wall_normal, pairs.idx), axis=-1) - gather(wall_depth, pairs.idx)


def wall_gap(pairs: Pairs, boundary, wall_normal, wall_depth):
    """Each particle's distance in front of the nearest solid surface ``[n]`` [m] and the boundary neighbour
    it was measured from ``[n]`` (whose ``wall_normal`` is that surface's normal).

    The smallest :func:`surface_distance` over the boundary neighbours in the
    support (``boundary`` ``[n]`` bool): the distance to the nearest of their
    planes. Behind a corner of the water the boundary particles' normals
    point at the corner and their planes cut it off diagonally, so near a
    corner this underestimates the distance. Where no boundary particle is in
    reach the gap is +inf and the neighbour the sentinel n.
    """
    n = wall_normal.shape[0]
    near = gather(boundary, pairs.idx) & (pairs.w > 0)
    gap_j = jnp.where(near, surface_distance(pairs, wall_normal, wall_depth), jnp.inf)
    k = jnp.argmin(gap_j, axis=1)
    gap = jnp.take_along_axis(gap_j, k[:, None], axis=1)[:, 0]
    nearest = jnp.where(jnp.isfinite(gap), jnp.take_along_axis(pairs.idx, k[:, None], axis=1)[:, 0], n)
    return gap, nearest


def no_penetration(velocity, wall_velocity, gap, normal, min_gap) -> jnp.ndarray:
    """``velocity`` ``[n, 2]`` without its part ``(u - u_wall) . n < 0`` where ``gap < min_gap`` [m].

    ``wall_velocity`` ``[n, 2]``: the velocity of the wall each particle is
    nearest to (the paddle's, or zero); ``gap`` ``[n]`` from :func:`wall_gap`
    and ``normal`` ``[n, 2]`` the ``wall_normal`` of the neighbour it returns. A particle moving away from the wall, or along it,
    keeps its velocity.
    """
    approach = jnp.sum((velocity - wall_velocity) * normal, axis=-1)
    stop = (gap < min_gap) & (approach < 0)
    return velocity - jnp.where(stop, approach, 0.0)[:, None] * normal
