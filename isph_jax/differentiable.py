"""Whole runs as pure functions of the dynamic parameters: ``jit``, ``vmap``, ``jvp`` and ``grad``.

:func:`prepare_run` fixes everything that shapes the compiled program (the
particle layout, the neighbour capacities, the number of steps and their
size) on the host; :func:`simulate` is then a pure function of
:class:`Controls` (``ln Kp``, ``H/h0``, ``Nw``, ``theta``)::

    run = prepare_run(scene, t_end=0.6)
    out = check(run, simulate(run, controls_of(scene)))   # jitted; raises SimulationError on a failure flag
    R, k2, _ = local_exponent(run, controls_of(scene))    # k2 = d ln R / d ln Kp, one forward pass
    dR = jax.grad(lambda lk: simulate(run, controls_of(scene)._replace(log_permeability=lk)).runup)(lk0)

What differs from :func:`isph_jax.simulate.run`
-----------------------------------------------
- **Fixed steps.** ``n_steps`` steps of one size ``dt`` (a whole number of
  checkpoint chunks), so that the run is one differentiable ``lax.scan`` and
  finite differences of whole runs see the same discrete map as the
  derivative. Each step still computes its natural (CFL, force, viscous)
  step; ``RunOutput.dt_ratio`` is the largest ``dt / dt_natural`` met, and
  :func:`check` rejects a run where it exceeds 1.
- **Fixed neighbour capacity.** An overflow cannot grow the list inside a
  traced function: it is flagged and :func:`check` raises with the capacity to
  set (``numerics.neighbour_capacity``). :func:`prepare_run` allocates with
  head room.
- **Runup sampled every step**, not every output frame, on device: the
  highest fluid particle within ``RUNUP_BAND_DP dp`` of the beach face with at
  least ``MIN_FLUID_NEIGHBOURS`` fluid neighbours within 2h, as
  :func:`isph_jax.runup.runup_of_frame` counts them with a kd-tree on the
  host (here the step's own neighbour list is used); the host measurement also
  asks that the particle be connected to the largest group of fluid
  particles, which a traced step does not check, so a clump of spray that
  collects on the face can count here and not there.

Gradients
---------
Which particles are neighbours, which are on the free surface or in the
runup band, and the warm start of the pressure solve carry no gradient (they
are selections); every number does. The pressure solve is differentiated
implicitly (``jax.lax.custom_linear_solve`` inside
:func:`isph_jax.pressure.solve_pressure`): the tangent and cotangent systems
are solved by the same CG, to the same tolerance, so derivatives are as
accurate as ``numerics.ppe_tol`` allows; derivative checks want a tight one.

The maximum in the runup has two derivatives:

- ``runup``: the subgradient, the derivative of the maximising particle's
  elevation at the maximising step (``jnp.max``); exact wherever the
  maximiser does not change under the perturbation.
- ``smooth_runup``: ``tau ln sum_{steps, particles} exp((z - h0) / tau)``,
  a soft maximum over every candidate of every step with temperature ``tau``
  [m] (``temperature``); smooth in every candidate's elevation (which
  particles are candidates stays a selection), above ``runup`` by at most
  ``tau ln(number of candidates)``, and equal to it as ``tau -> 0``.

Reverse mode stores the carry at chunk boundaries and recomputes each chunk
(``jax.checkpoint`` around a scan of ``chunk`` steps), so memory grows like
``n_steps / chunk + chunk``, smallest at ``chunk ~ sqrt(n_steps)`` (the default).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .kernels import SUPPORT
from .pairs import gather
from .runup import MIN_FLUID_NEIGHBOURS, RUNUP_BAND_DP, Beach
from .scene import Scene, smoothing_length
from .scene.build import Layout
from .simulate import SimulationError, prepare
from .state import Flag, Params, Particles, State, describe_flags
from .step import StepConfig, make_step

NEIGHBOUR_HEADROOM = 1.5
"""Neighbour capacity over that of the initial layout (a fixed run cannot grow its list)."""


class Controls(NamedTuple):
    """The dynamic parameters a fixed run is a function of (traced scalars, or None).

    log_permeability: ``ln Kp`` [ln m^2]; porosity: ``Nw``; height_ratio:
    ``H / h0``; theta: free-surface threshold. None where the run cannot vary
    it: ``ln Kp`` and ``Nw`` without a porous medium, ``H / h0`` without a
    paddle (a wave started from its profile is laid out on the host, see
    ``wave.generation``). The particle layout (and with it the porous lattice
    spacing dp/sqrt(Nw) and h) stays that of the scene: a derivative with
    respect to ``Nw`` is one of the model at a fixed discretisation.
    The free surface is a selection (``ratio < theta``): ``theta`` moves
    which particles are on it, and its derivative is zero.
    """

    log_permeability: jnp.ndarray | None
    height_ratio: jnp.ndarray | None
    porosity: jnp.ndarray | None
    theta: jnp.ndarray


class RunOutput(NamedTuple):
    """What :func:`simulate` returns.

    runup, smooth_runup: ``R`` [m] (module docstring); runup_step: the step
    index (1-based) at which ``runup`` was reached, ``-1`` if no particle was
    ever on the beach face; kinetic_energy: ``sum_i m |u_i|^2 / 2`` of the
    fluid at the end [J/m]; state: the final state; flags: OR of every step's
    failure bits; first_failure: first failed step (1-based) or ``-1``;
    max_residual: largest PPE true relative residual; dt_ratio: largest
    ``dt / dt_natural``.
    """

    runup: jnp.ndarray
    smooth_runup: jnp.ndarray
    runup_step: jnp.ndarray
    kinetic_energy: jnp.ndarray
    state: State
    flags: jnp.ndarray
    first_failure: jnp.ndarray
    max_residual: jnp.ndarray
    dt_ratio: jnp.ndarray


@dataclass(frozen=True)
class FixedRun:
    """A scene made ready for :func:`simulate` (see :func:`prepare_run`).

    config: the step's static structure; n_steps, dt [s], chunk: the steps,
    their size and the steps per checkpointed chunk (``n_steps`` is a whole
    number of chunks); beach: where runup is measured (None: no runup);
    temperature: of ``smooth_runup`` [m]; layout, particles, params, state:
    as in :class:`isph_jax.simulate.Simulation`.
    """

    scene: Scene
    layout: Layout
    config: StepConfig
    n_steps: int
    dt: float
    chunk: int
    beach: Beach | None
    temperature: float
    particles: Particles
    params: Params
    state: State

    @property
    def t_end(self) -> float:
        return self.n_steps * self.dt

    @property
    def structure(self) -> Structure:
        """What shapes the compiled program (hashable): runs of equal structure share one compilation."""
        return Structure(
            config=self.config,
            n_steps=self.n_steps,
            dt=self.dt,
            chunk=self.chunk,
            beach=self.beach,
            temperature=self.temperature,
            dp=float(self.scene.numerics.dp),
            h=float(smoothing_length(self.scene)),
            name=self.scene.name,
        )


class Structure(NamedTuple):
    """The static part of a :class:`FixedRun` (the jit cache key of :func:`simulate`)."""

    config: StepConfig
    n_steps: int
    dt: float
    chunk: int
    beach: Beach | None
    temperature: float
    dp: float
    h: float
    name: str


def prepare_run(
    scene: Scene,
    t_end: float | None = None,
    dt: float | None = None,
    chunk: int | None = None,
    temperature: float | None = None,
) -> FixedRun:
    """Build the scene and fix the run's structure (host side, before compute).

    ``t_end``: simulated time (default ``run.t_end``); ``dt``: the largest step
    allowed (default ``numerics.dt_max``), lowered so that a whole number of
    chunks lands on ``t_end``; ``chunk``: steps per checkpointed chunk
    (default ``ceil(sqrt(steps))``); ``temperature``: of the smooth runup
    (default dp / 4).
    """
    t_end = float(scene.run.t_end if t_end is None else t_end)
    dt_max = float(scene.numerics.dt_max if dt is None else dt)
    if not (t_end > 0 and math.isfinite(t_end)):
        raise ValueError(f"t_end = {t_end!r} must be a positive number of seconds")
    if not (dt_max > 0 and math.isfinite(dt_max)):
        raise ValueError(f"dt = {dt_max!r} must be a positive number of seconds")
    steps = math.ceil(t_end / dt_max - 1e-9)
    chunk = int(chunk or math.ceil(math.sqrt(steps)))
    if chunk < 1:
        raise ValueError(f"chunk = {chunk} must be at least 1 step")
    n_steps = chunk * math.ceil(steps / chunk)
    sim = prepare(scene)
    spec = sim.config.neighbours
    if not scene.numerics.neighbour_capacity:
        spec = spec._replace(capacity=math.ceil(NEIGHBOUR_HEADROOM * spec.capacity))
    config = dataclasses.replace(sim.config, neighbours=spec)
    dtype = jnp.dtype(scene.dtype)
    state = sim.state._replace(dt=jnp.asarray(t_end / n_steps, dtype))
    return FixedRun(
        scene=scene,
        layout=sim.layout,
        config=config,
        n_steps=n_steps,
        dt=t_end / n_steps,
        chunk=chunk,
        beach=sim.layout.beach,
        temperature=float(scene.numerics.dp / 4 if temperature is None else temperature),
        particles=sim.particles,
        params=sim.params,
        state=state,
    )


def controls_of(scene: Scene) -> Controls:
    """The scene's own controls (float64 scalars, None where the scene cannot vary them; see :class:`Controls`)."""
    from .scene.schema import permeability_of

    porous = bool(scene.porous)
    paddle = scene.wave.get("generation") == "paddle"

    def a(x):
        return jnp.asarray(x, jnp.float64)

    return Controls(
        log_permeability=a(math.log(permeability_of(scene))) if porous else None,
        height_ratio=a(scene.wave.height_ratio) if paddle else None,
        porosity=a(scene.porous.porosity) if porous else None,
        theta=a(scene.numerics.theta),
    )


def params_with(structure: Structure, params: Params, controls: Controls) -> Params:
    """``params`` with the controls' values (cast to the params' dtype).

    Raises ValueError (at trace time) for a control the run cannot vary.
    """
    dtype = params.h.dtype
    porous = structure.config.porous is not None
    paddle = structure.config.paddle is not None
    for name, allowed, why in (
        ("log_permeability", porous, "the scene has no porous medium"),
        ("porosity", porous, "the scene has no porous medium"),
        (
            "height_ratio",
            paddle,
            "the wave is laid out from its profile on the host (wave.generation = 'profile'); "
            "H/h0 is a control of paddle-generated waves",
        ),
    ):
        if getattr(controls, name) is not None and not allowed:
            raise ValueError(f"controls.{name} must be None for {structure.name}: {why}")

    def a(x):
        return jnp.asarray(x).astype(dtype)

    out = params._replace(theta=a(controls.theta))
    if porous:
        out = out._replace(permeability=jnp.exp(a(controls.log_permeability)), porosity=a(controls.porosity))
    if paddle:
        out = out._replace(wave_height=a(controls.height_ratio) * params.still_depth)
    return out


class _Carry(NamedTuple):
    state: State
    runup: jnp.ndarray
    runup_step: jnp.ndarray
    soft: jnp.ndarray  # ln sum exp(z / tau) so far
    flags: jnp.ndarray
    first_failure: jnp.ndarray
    max_residual: jnp.ndarray
    dt_ratio: jnp.ndarray


FLOOR = -1.0e3
"""Elevation [m] standing in for "no candidate" (finite, so that no gradient meets an infinity)."""


def beach_candidates(structure: Structure, r, idx, fluid) -> jnp.ndarray:
    """``[n]`` bool: fluid particles on the beach face that belong to the water body (no gradient)."""
    b = structure.beach
    r = jax.lax.stop_gradient(r)
    n = r.shape[0]
    s = math.hypot(1.0, b.slope_cot)
    distance = (b.slope_cot * r[:, 1] - (r[:, 0] - b.toe_x)) / s
    x = r[:, 0]
    on_face = fluid & (x >= b.toe_x) & (x <= b.end_x) & (distance <= RUNUP_BAND_DP * structure.dp)
    valid = idx < n
    dx = r[:, None, :] - gather(r, idx)
    cutoff = SUPPORT * structure.h
    near = valid & gather(fluid, idx) & (jnp.sum(dx * dx, axis=-1) < cutoff**2)
    count = jnp.sum(near, axis=1) - 1  # self excluded
    return on_face & (count >= MIN_FLUID_NEIGHBOURS)


def simulate(run: FixedRun, controls: Controls) -> RunOutput:
    """The whole run as a pure function of ``controls`` (jit, vmap, jvp, grad; module docstring).

    Jitted with the run's :attr:`~FixedRun.structure` static and its arrays as
    arguments, so runs of one structure (a sweep over a number) compile once.
    """
    return _simulate(run.structure, run.particles, run.params, run.state, controls)


@functools.partial(jax.jit, static_argnums=0)
def _simulate(structure: Structure, particles: Particles, params: Params, state: State, controls: Controls):
    step = make_step(structure.config)
    params = params_with(structure, params, controls)
    dtype = state.position.dtype
    dt = jnp.asarray(structure.dt, dtype)
    fluid = particles.fluid
    h0 = params.still_depth
    tau = jnp.asarray(structure.temperature, dtype)

    def one(carry: _Carry, _):
        st = carry.state
        new, info = step(st, particles, params, dt)
        index = new.step
        failed = info.flags != 0
        out = carry._replace(
            state=new,
            flags=carry.flags | info.flags,
            first_failure=jnp.where((carry.first_failure < 0) & failed, index, carry.first_failure),
            max_residual=jnp.maximum(carry.max_residual, info.residual),
            dt_ratio=jnp.maximum(carry.dt_ratio, dt / info.dt_next),
        )
        if structure.beach is not None:
            candidates = beach_candidates(structure, new.position, info.neighbours, fluid)
            z = jnp.where(candidates, new.position[:, 1] - h0, FLOOR)
            top = jnp.max(z)
            higher = top > out.runup
            soft = jax.nn.logsumexp(jnp.where(candidates, z / tau, FLOOR / tau))
            out = out._replace(
                runup=jnp.maximum(out.runup, top),
                runup_step=jnp.where(higher & jnp.any(candidates), index, out.runup_step),
                soft=jnp.logaddexp(out.soft, soft),
            )
        return out, None

    @jax.checkpoint
    def chunk(carry, _):
        return jax.lax.scan(one, carry, None, length=structure.chunk)[0], None

    start = _Carry(
        state=state._replace(dt=dt),
        runup=jnp.asarray(FLOOR, dtype),
        runup_step=jnp.asarray(-1, jnp.int32),
        soft=jnp.asarray(FLOOR / structure.temperature, dtype),
        flags=jnp.asarray(0, jnp.int32),
        first_failure=jnp.asarray(-1, jnp.int32),
        max_residual=jnp.asarray(0.0, dtype),
        dt_ratio=jnp.asarray(0.0, dtype),
    )
    end, _ = jax.lax.scan(chunk, start, None, length=structure.n_steps // structure.chunk)
    u = jnp.where(fluid[:, None], end.state.velocity, 0.0)
    return RunOutput(
        runup=end.runup,
        smooth_runup=tau * end.soft,
        runup_step=end.runup_step,
        kinetic_energy=0.5 * params.mass * jnp.sum(u * u),
        state=end.state,
        flags=end.flags,
        first_failure=end.first_failure,
        max_residual=end.max_residual,
        dt_ratio=end.dt_ratio,
    )


def simulate_batch(run: FixedRun, controls: Controls) -> RunOutput:
    """:func:`simulate` vmapped over the controls given as 1-D arrays (one compiled program for the batch).

    A control that is a scalar (or None) is shared by every member, e.g.
    ``controls_of(scene)._replace(log_permeability=jnp.log(kp_series))`` runs a
    permeability series; every output gains a leading batch axis. The members
    share the particle layout, the steps and the neighbour capacity.
    """
    axes = Controls(*(None if x is None or jnp.ndim(x) == 0 else 0 for x in controls))
    sizes = {jnp.shape(x)[0] for x, a in zip(controls, axes, strict=True) if a == 0}
    if len(sizes) != 1:
        raise ValueError(f"simulate_batch needs at least one batched control, all of one length; got lengths {sizes}")
    return _simulate_batch(run.structure, axes, run.particles, run.params, run.state, controls)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _simulate_batch(structure: Structure, axes: Controls, particles, params, state, controls):
    def one(c):
        return _simulate(structure, particles, params, state, c)

    return jax.vmap(one, in_axes=(axes,))(controls)


def check(run: FixedRun, out: RunOutput) -> RunOutput:
    """Raise :class:`~isph_jax.simulate.SimulationError` if ``out`` (host values, one run or a batch) failed.

    Failure flags (neighbour overflow with the capacity to set, divergence,
    unconverged pressure solve, a particle leaving the domain), a fixed step
    above the natural one, or a beach run on which no particle reached the
    beach face. Returns ``out`` unchanged otherwise.
    """
    flags = np.atleast_1d(np.asarray(out.flags))
    first = np.atleast_1d(np.asarray(out.first_failure))
    ratio = np.atleast_1d(np.asarray(out.dt_ratio))
    where = run.scene.name
    problems = []
    for k in range(len(flags)):
        member = f" (batch member {k})" if len(flags) > 1 else ""
        f = int(flags[k])
        if f:
            t = int(first[k]) * run.dt
            text = f"step {int(first[k])} at t = {t:.6g} s{member} failed: {describe_flags(f)}"
            if f & int(Flag.NEIGHBOUR_OVERFLOW):
                text += (
                    f"; the neighbour capacity is fixed in a differentiable run: set numerics.neighbour_capacity "
                    f"above {run.config.neighbours.capacity}"
                )
            problems.append(text)
        elif ratio[k] > 1.0 + 1e-9:  # dt = t_end / n_steps may round an ulp above a capped natural step
            problems.append(
                f"the fixed step dt = {run.dt:.4g} s is {ratio[k]:.3g} times the natural (CFL, force, viscous) "
                f"step somewhere in the run{member}: pass a smaller dt to prepare_run"
            )
    if run.beach is not None and not problems:
        steps = np.atleast_1d(np.asarray(out.runup_step))
        if np.any(steps < 0):
            problems.append(f"no water-body particle reached the beach face in {run.t_end:.4g} s: run longer")
    if problems:
        raise SimulationError(f"{where}: " + "; ".join(problems), {"status": "failed", "problems": problems})
    return out


def local_exponent(run: FixedRun, controls: Controls, smooth: bool = False):
    """``(R, k2, out)`` with ``k2 = d ln R / d ln Kp`` from one forward-mode pass (``jax.jvp``).

    ``R`` is the runup (``smooth``: the smooth runup); ``k2`` the local exponent
    of the permeable runup law ``R = k1 Rs (Kp / h0^2)^k2`` at this ``Kp``;
    ``out`` the run's :class:`RunOutput` (for :func:`check`). Compiled once per
    run structure.
    """
    return _local_exponent(run.structure, bool(smooth), run.particles, run.params, run.state, controls)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _local_exponent(structure: Structure, smooth: bool, particles, params, state, controls):
    def runup(log_kp):
        out = _simulate(structure, particles, params, state, controls._replace(log_permeability=log_kp))
        return out.smooth_runup if smooth else out.runup, out

    lk = jnp.asarray(controls.log_permeability, jnp.float64)
    (r, out), (dr, _) = jax.jvp(runup, (lk,), (jnp.ones_like(lk),))
    return r, dr / r, out
