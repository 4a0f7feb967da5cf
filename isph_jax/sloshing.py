"""The first sloshing mode of a closed rectangular tank in linear potential theory (a check with a known answer).

Water of depth h0 in a tank of inner length L, bed at z = 0, walls at x = 0
and x = L. The first mode has the wavenumber ``k = pi / L``, the frequency
``omega^2 = g k tanh(k h0)`` and the velocity potential

    phi = a omega / (k sinh(k h0)) cos(k x) cosh(k z) cos(omega t),

so that the surface is ``eta = a sin(omega t) cos(k x)``: at t = 0 the surface
is flat and the water moves with the largest velocity of the cycle. The
``sloshing-tank`` scene starts from that state; :func:`modal_velocity` reads
the mode's velocity back from the particles, and its first zero is at a
quarter period.
"""

from __future__ import annotations

import numpy as np


def wavenumber(length: float) -> float:
    """``k = pi / L`` [1/m] of the first mode."""
    return np.pi / length


def frequency(length: float, depth: float, g: float) -> float:
    """``omega = sqrt(g k tanh(k h0))`` [rad/s] of the first mode (linear theory)."""
    k = wavenumber(length)
    return float(np.sqrt(g * k * np.tanh(k * depth)))


def mode_shape(points, length: float, depth: float) -> np.ndarray:
    """Velocity of the mode per unit surface velocity at x = 0, ``grad(cos(k x) cosh(k z)) / (k sinh(k h0))`` ``[n, 2]``.

    Normalised so that its vertical component at the still surface is
    ``cos(k x)``. ``points`` ``[n, 2]``: (x, z) with the bed at z = 0.
    """
    k = wavenumber(length)
    x, z = np.asarray(points)[:, 0], np.asarray(points)[:, 1]
    return np.stack([-np.sin(k * x) * np.cosh(k * z), np.cos(k * x) * np.sinh(k * z)], axis=1) / np.sinh(k * depth)


def initial_velocity(points, length: float, depth: float, amplitude: float, g: float) -> np.ndarray:
    """``[n, 2]`` [m/s]: the mode's velocity at t = 0 for a surface amplitude ``amplitude`` [m]."""
    return amplitude * frequency(length, depth, g) * mode_shape(points, length, depth)


def modal_velocity(position, velocity, length: float, depth: float) -> float:
    """Least-squares coefficient [m/s] of :func:`mode_shape` in the particles' velocities (fluid particles only).

    ``a omega cos(omega t)`` for the linear mode: the amplitude times the
    frequency at t = 0, zero at a quarter period.
    """
    shape = mode_shape(position, length, depth)
    return float(np.sum(np.asarray(velocity) * shape) / np.sum(shape * shape))


def zeros(times, values) -> np.ndarray:
    """The times [s] at which a sampled series changes sign (linear interpolation), in order.

    Samples that are exactly zero separate the series' signs rather than carry one: where the
    series goes from one sign through them to the other, that is one zero, at the first of them;
    where it comes back to the same sign, or where they start or end the series, none.
    """
    times, values = np.asarray(times, float), np.asarray(values, float)
    k = np.flatnonzero(values != 0)  # a and b: consecutive non-zero samples of opposite sign
    change = np.sign(values[k[:-1]]) != np.sign(values[k[1:]])
    a, b = k[:-1][change], k[1:][change]
    interpolated = times[a] + (times[b] - times[a]) * values[a] / (values[a] - values[b])
    return np.where(b == a + 1, interpolated, times[a + 1])


def first_zero(times, values) -> float | None:
    """The first time [s] at which a sampled series changes sign (linear interpolation), or None."""
    found = zeros(times, values)
    return float(found[0]) if len(found) else None
