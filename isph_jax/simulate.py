"""The driver: jitted chunks of steps on device, flags checked on the host between chunks.

A chunk is one ``lax.while_loop`` that advances until the next output time
(landing on it exactly), at most ``numerics.chunk_steps`` steps, or the first
failed step. A failed step is not committed, so the carry always holds the
last good state. The host then

- grows the neighbour capacities and continues on a neighbour overflow (the
  step that overflowed is simply redone with the larger list),
- writes the last good frame and raises :class:`SimulationError` naming the
  step, the time and the cause on any other failure,
- writes output frames and updates the progress line otherwise.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import sys
import threading
import time as _time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from . import neighbours
from .kernels import SUPPORT, lattice_gradient_factor, lattice_kernel_sum, lattice_laplacian_factor
from .physics import porosity
from .physics.porosity import Medium
from .scene import Scene, scene_to_toml, smoothing_length
from .scene.build import Layout, build_layout, lattice_fill
from .scene.schema import permeability_of
from .state import Flag, Kind, Params, Particles, State, describe_flags
from .step import StepConfig, make_step


class SimulationError(RuntimeError):
    """A run stopped on a failure flag; ``summary`` holds what was written."""

    def __init__(self, message: str, summary: dict):
        super().__init__(message)
        self.summary = summary


class Frame(NamedTuple):
    """One output frame (host arrays): time [s] and the per-particle fields.

    porosity: the apparent porosity Nw_i of every particle (1 in clear water
    and for the boundary), only in scenes with a porous medium, else None.
    """

    time: float
    position: np.ndarray
    velocity: np.ndarray
    pressure: np.ndarray
    kind: np.ndarray
    free_surface: np.ndarray
    porosity: np.ndarray | None = None


@dataclass
class RunResult:
    """What :func:`run` returns: final state, frames kept in memory, the summary."""

    scene: Scene
    state: State
    frames: list[Frame]
    summary: dict
    out: Path | None = None


@dataclass
class Simulation:
    """A scene made ready to run: particles, static config, dynamic parameters, initial state."""

    scene: Scene
    layout: Layout
    config: StepConfig
    particles: Particles
    params: Params
    state: State


def wave_of(scene: Scene) -> tuple[float, float]:
    """``(H, h0)`` [m] of a flume scene, ``(0, 0)`` for scenes without a wave."""
    if "height_ratio" not in scene.wave:
        return 0.0, 0.0
    h0 = scene.geometry.still_depth
    return scene.wave.height_ratio * h0, h0


def params_from_scene(scene: Scene) -> Params:
    """Every number of the scene as a traced scalar of the scene's dtype."""
    dtype = jnp.dtype(scene.dtype)
    ph, nu = scene.physics, scene.numerics
    dp = nu.dp
    h = smoothing_length(scene)

    def a(x):
        return jnp.asarray(x, dtype)

    wave_height, still_depth = wave_of(scene)
    porous = bool(scene.porous)
    spacing_over_h = dp / h if porous else 1.0 / nu.h_over_dp
    return Params(
        gravity=a(ph.gravity),
        density=a(ph.density),
        viscosity=a(ph.viscosity),
        smagorinsky=a(ph.smagorinsky),
        dp=a(dp),
        h=a(h),
        mass=a(ph.density * dp**2),
        # Clear-water lattice (spacing dp); inside a porous medium the step takes
        # them per particle from the medium's tables.
        lattice_sum=a(lattice_kernel_sum(spacing_over_h, nu.lattice)),
        surface_lattice_sum=a(lattice_kernel_sum(1.0 / nu.h_over_dp, nu.lattice)),
        gradient_factor=a(lattice_gradient_factor(spacing_over_h, nu.lattice) if nu.lattice_correction else 1.0),
        laplacian_factor=a(lattice_laplacian_factor(spacing_over_h, nu.lattice) if nu.lattice_correction else 1.0),
        gamma=a(nu.gamma),
        theta=a(nu.theta),
        moment_threshold=a(nu.moment_threshold),
        cfl=a(nu.cfl),
        force_factor=a(nu.force_factor),
        viscous_factor=a(nu.viscous_factor),
        dt_max=a(nu.dt_max),
        dt_min=a(nu.dt_min),
        ppe_tol=a(nu.ppe_tol),
        ppe_max_residual=a(nu.ppe_max_residual),
        wave_height=a(wave_height),
        still_depth=a(still_depth),
        porosity=a(scene.porous.porosity if porous else 1.0),
        permeability=a(permeability_of(scene) if porous else 1.0),
    )


def medium_of(scene: Scene, layout: Layout, dtype=jnp.float64) -> Medium | None:
    """The fill grid and lattice tables of the scene's porous medium (host, once), or None."""
    region = layout.porous
    if region is None:
        return None
    n = scene.numerics
    h = smoothing_length(scene)
    # rho_p: the porous particles' kernel sum at a site deep inside their lattice.
    patch = lattice_fill(-3 * h, 3 * h, -3 * h, 3 * h, region.spacing, n.lattice, region.lattice)
    centre = patch[np.argmin(np.sum(patch**2, axis=1))]
    interior = porosity.kernel_sums(centre[None], patch, h)[0]
    origin, spacing, fill = porosity.fill_grid(region.particles, h, n.dp, interior)
    kappa_lo, kappa_hi = h * math.sqrt(region.porosity) / n.dp, h / n.dp
    tables = porosity.factor_tables(0.99 * kappa_lo, 1.01 * kappa_hi, n.lattice, n.lattice_correction)

    def a(x):
        return jnp.asarray(x, dtype)

    return Medium(a(origin), a(spacing), a(fill), *(a(t) for t in tables))


def relaxed(scene: Scene, layout: Layout, medium: Medium | None) -> Layout:
    """``layout`` with its lattice seams relaxed (float64), pressures kept hydrostatic.

    The seams are where two lattices meet: clear water and a porous medium
    (``medium`` given), and the lattice turned along a solid slope and the
    scene lattice (see :func:`isph_jax.scene.build.container`). At porous
    interfaces :func:`~isph_jax.physics.porosity.interface_gaps` first gives
    where water is missing beside the medium's surface (a periodic scene,
    whose medium fills the period, has none to fill); the new particles take
    the hydrostatic pressure of their nearest fluid neighbour's water column.
    Then :func:`~isph_jax.physics.porosity.relax_interfaces` moves the
    particles of :attr:`Layout.relax`, with the :attr:`Layout.lid` (if any)
    as fixed water above the surface.
    """
    params = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), params_from_scene(scene))
    rho, g = scene.physics.density, np.asarray(scene.physics.gravity)
    if medium is not None and layout.periodic_length is None:
        fluid = layout.kind == 0
        spacing = max(scene.numerics.dp, layout.porous.spacing)
        gaps = porosity.interface_gaps(layout.position, fluid, layout.relax[0], medium, params, spacing)
        if len(gaps):
            _, nearest = cKDTree(layout.position[fluid]).query(gaps)
            nearest = np.flatnonzero(fluid)[nearest]
            column = layout.pressure[nearest] + rho * (gaps - layout.position[nearest]) @ g
            layout = layout.with_fluid(gaps, np.maximum(column, 0.0))
    h = smoothing_length(scene)
    movable, interior = layout.relax
    fluid = layout.kind == 0
    position, pressure, water = layout.position, layout.pressure, fluid
    if layout.lid is not None:
        # The lid takes part as fixed water above the surface, then goes.
        lid, lid_p = layout.lid
        none = np.zeros(len(lid), bool)
        position, pressure = np.concatenate([position, lid]), np.concatenate([pressure, lid_p])
        movable, interior, water = (
            np.concatenate([a, b]) for a, b in [(movable, none), (interior, none), (fluid, ~none)]
        )
    spec = neighbours.allocate(position, SUPPORT * h, layout.bounds, layout.periodic_length)
    moved = porosity.relax_interfaces(position, movable, interior, medium, params, spec, water, pressure)
    moved = np.asarray(moved)[: len(layout.kind)]
    shift = moved - layout.position
    pressure = np.maximum(layout.pressure + rho * shift @ g, 0.0)
    surface = np.where(fluid[:, None], moved, layout.surface)
    return dataclasses.replace(layout, position=moved, pressure=pressure, surface=surface)


def prepare(scene: Scene) -> Simulation:
    """Build the particles of ``scene`` and everything a run needs (host side, before compute)."""
    layout = build_layout(scene)
    dtype = jnp.dtype(scene.dtype)
    h = smoothing_length(scene)
    cap = scene.numerics.neighbour_capacity or None
    medium = medium_of(scene, layout)
    if layout.relax is not None:
        layout = relaxed(scene, layout, medium)
    spec = neighbours.allocate(layout.position, SUPPORT * h, layout.bounds, layout.periodic_length, capacity=cap)
    if medium is not None:
        medium = jax.tree_util.tree_map(lambda a: a.astype(dtype), medium)
    config = StepConfig(
        neighbours=spec,
        turbulence=bool(scene.physics.turbulence),
        ppe_maxiter=scene.numerics.ppe_maxiter,
        paddle=None if layout.paddle is None else scene.wave.paddle_motion,
        porous=None if layout.porous is None else scene.porous.drag_weight,
        surface_suction=bool(scene.numerics.surface_suction),
    )
    offset = layout.surface - layout.position
    depth = np.linalg.norm(offset, axis=1)
    normal = np.where(depth[:, None] > 0, offset / np.where(depth > 0, depth, 1.0)[:, None], 0.0)
    particles = Particles(
        kind=jnp.asarray(layout.kind),
        mirror=jnp.asarray(layout.mirror),
        wall_normal=jnp.asarray(normal, dtype),
        wall_depth=jnp.asarray(depth, dtype),
        wall_planes=jnp.asarray(layout.planes, dtype),
        paddle=jnp.asarray(np.zeros(len(layout.kind), bool) if layout.paddle is None else layout.paddle),
        rest_position=jnp.asarray(layout.position, dtype),
        paddle_cover=jnp.asarray(
            np.full(len(layout.kind), np.inf) if layout.paddle_cover is None else layout.paddle_cover, dtype
        ),
        medium=medium,
    )
    state = State(
        position=jnp.asarray(layout.position, dtype),
        velocity=jnp.asarray(layout.velocity, dtype),
        pressure=jnp.asarray(layout.pressure, dtype),
        free_surface=jnp.zeros(len(layout.kind), bool),
        time=jnp.asarray(0.0, jnp.float64),
        dt=jnp.asarray(scene.numerics.dt_init, dtype),
        step=jnp.asarray(0, jnp.int32),
    )
    return Simulation(scene, layout, config, particles, params_from_scene(scene), state)


class ChunkStats(NamedTuple):
    """Per-chunk accumulators carried through the while loop."""

    flags: jnp.ndarray
    steps: jnp.ndarray
    max_residual: jnp.ndarray
    sum_residual: jnp.ndarray
    min_dt: jnp.ndarray
    max_dt: jnp.ndarray


LANDING_SLACK = 1e-3
"""Fraction of a step by which the steps to the next output may exceed the CFL step.

The steps to an output time share what is left evenly: ``n = ceil(left / dt)``.
Rounding in the accumulated time leaves ``left`` a hair above a whole number
of steps, which without the slack adds a step to the interval or, before the
last step, splits it into two halves. The pressure is not indifferent to dt
(the density term of the source goes as 1 / dt^2): in still water at an
output every 20 steps of dt_max, the frames after such a split were off
hydrostatic by -12.6 % of rho g h0 on average instead of -2.2 %, and most
intervals took 21 steps of 0.952 dt instead of 20. With the slack a step
is at most 0.1 % longer than the CFL step (float32 times carry relative errors
of ~1e-4 of a step at t ~ 1 s)."""


def make_advance(config: StepConfig):
    """Jitted ``advance(state, particles, params, t_stop, max_steps) -> (state, ChunkStats)``."""
    step = make_step(config)

    def advance(state: State, particles: Particles, params: Params, t_stop, max_steps):
        def cond(carry):
            st, stats = carry
            return (t_stop - st.time > 1e-12) & (stats.steps < max_steps) & (stats.flags == 0)

        def body(carry):
            st, stats = carry
            remaining = t_stop - st.time
            n_left = jnp.maximum(jnp.ceil(remaining / st.dt.astype(remaining.dtype) - LANDING_SLACK), 1.0)
            dt = (remaining / n_left).astype(st.dt.dtype)
            new, info = step(st, particles, params, dt)
            # Land exactly on t_stop: dt is rounded to the state's dtype, and in
            # float32 the sum would stop a hair short and force a ~1e-11 s step.
            new = new._replace(time=jnp.where(n_left <= 1.0, t_stop, new.time))
            ok = info.flags == 0
            st = jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), new, st)
            res = jnp.where(ok, info.residual, 0.0)
            stats = ChunkStats(
                flags=info.flags,
                steps=stats.steps + ok.astype(jnp.int32),
                max_residual=jnp.maximum(stats.max_residual, res),
                sum_residual=stats.sum_residual + res,
                min_dt=jnp.where(ok, jnp.minimum(stats.min_dt, dt), stats.min_dt),
                max_dt=jnp.where(ok, jnp.maximum(stats.max_dt, dt), stats.max_dt),
            )
            return st, stats

        dtype = state.dt.dtype
        stats = ChunkStats(
            flags=jnp.asarray(0, jnp.int32),
            steps=jnp.asarray(0, jnp.int32),
            max_residual=jnp.asarray(0.0, dtype),
            sum_residual=jnp.asarray(0.0, dtype),
            min_dt=jnp.asarray(jnp.inf, dtype),
            max_dt=jnp.asarray(0.0, dtype),
        )
        return jax.lax.while_loop(cond, body, (state, stats))

    return jax.jit(advance)


_COMPILED: dict = {}


def compiled_advance(config: StepConfig, state: State, particles: Particles, params: Params, t_stop, max_steps):
    """The compiled chunk for this structure and precision, and the seconds spent compiling it now.

    Compiled ahead of time so that compile time can be reported apart from run
    time; kept for the process, so a second run of the same scene structure
    (a sweep over a number, a resumed run) does not compile again.
    """
    key = (config, str(state.position.dtype))
    if key in _COMPILED:
        return _COMPILED[key], 0.0
    t0 = _time.perf_counter()
    _COMPILED[key] = make_advance(config).lower(state, particles, params, t_stop, max_steps).compile()
    return _COMPILED[key], _time.perf_counter() - t0


def frame_of(state: State, particles: Particles, medium: porosity.HostMedium | None = None) -> Frame:
    """Host copy of the output fields of ``state`` (with the porosity field where ``medium`` is given)."""
    position = np.asarray(state.position)
    kind = np.asarray(particles.kind, dtype=np.int8)
    nw = None
    if medium is not None:
        nw = np.where(kind == Kind.FLUID, medium.porosity(position), 1.0)
    return Frame(
        time=float(state.time),
        position=position,
        velocity=np.asarray(state.velocity),
        pressure=np.asarray(state.pressure),
        kind=kind,
        free_surface=np.asarray(state.free_surface, dtype=bool),
        porosity=nw,
    )


class Progress:
    """One status line on stderr: simulated time, steps/s and ETA."""

    def __init__(self, t_end: float, enabled: bool, stream=None, start_time: float = 0.0, start_steps: int = 0):
        self.t_end, self.enabled = t_end, enabled
        # A resumed run: rates count from where this session started.
        self.t0, self.steps0 = start_time, start_steps
        self.stream = stream or sys.stderr
        self.start = _time.perf_counter()
        # On a terminal the line is redrawn; in a log file a line is written per tenth of the run.
        self.redraw = bool(getattr(self.stream, "isatty", lambda: False)())
        self.next_tenth = 1

    def update(self, t: float, steps: int) -> None:
        if not self.enabled:
            return
        elapsed = max(_time.perf_counter() - self.start, 1e-9)
        rate = (t - self.t0) / elapsed
        eta = (self.t_end - t) / rate if rate > 0 else float("inf")
        eta_s = f"{int(eta) // 60:d}:{int(eta) % 60:02d}" if math.isfinite(eta) else "?"
        width = 24
        done = int(width * min(t / self.t_end, 1.0))
        bar = "#" * done + "-" * (width - done)
        line = f"[{bar}] t = {t:.4f}/{self.t_end:.4f} s  {steps} steps  {(steps - self.steps0) / elapsed:.1f} steps/s  ETA {eta_s}"
        if self.redraw:
            self.stream.write("\r" + line + " ")
        elif t >= self.next_tenth * self.t_end / 10 - 1e-12:
            self.stream.write(line + "\n")
            self.next_tenth = int(10 * t / self.t_end + 1e-9) + 1
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.redraw:
            self.stream.write("\n")
            self.stream.flush()


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by SIGINT or SIGTERM after writing a checkpoint; ``summary`` holds what was written.

    A ``KeyboardInterrupt``, so code that does not know it treats it as Ctrl-C.
    ``signal`` is the signal number; ``directory`` the run's output directory,
    which :func:`resume` continues.
    """

    def __init__(self, message: str, summary: dict, signum: int, directory: Path):
        super().__init__(message)
        self.summary, self.signal, self.directory = summary, signum, directory


class _Signals:
    """SIGINT/SIGTERM handlers for the duration of a run that can checkpoint.

    The first signal is remembered and the run stops at the end of the current
    device call, after writing a checkpoint; a second SIGINT stops at once
    (``KeyboardInterrupt``). Outside the main thread (a sweep on a dask worker)
    no handler is installed.
    """

    def __init__(self, enabled: bool):
        self.received: int | None = None
        self.previous: dict = {}
        self.enabled = enabled and threading.current_thread() is threading.main_thread()

    def _handle(self, signum, frame) -> None:
        if self.received is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.received = signum

    def __enter__(self) -> _Signals:
        if self.enabled:
            for signum in (signal.SIGINT, signal.SIGTERM):
                self.previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)


RESUMABLE_FIELDS = ("run.t_end", "run.checkpoint_interval")
"""Scene fields a resumed run may change (extend a finished run, checkpoint more often)."""


def run(
    scene: Scene,
    out: str | Path | None = None,
    t_end: float | None = None,
    progress: bool = False,
    keep_frames: bool = True,
    resume: bool = False,
) -> RunResult:
    """Run ``scene`` to ``t_end`` (default ``scene.run.t_end``).

    Writes ``out/particles.h5`` (a frame every ``run.output_interval``),
    ``out/summary.json`` and ``out/checkpoint.h5`` (every
    ``run.checkpoint_interval`` wall seconds, and at the end) when ``out`` is
    given; keeps the frames in memory when ``keep_frames``. Raises
    :class:`SimulationError` (after writing the last good frame and a summary
    with the failure) if a step fails.

    With ``out``, SIGINT and SIGTERM stop the run at the end of the current
    device call with a checkpoint written, raising :class:`RunInterrupted`.
    ``resume=True`` continues the run in ``out`` from its checkpoint
    (``scene`` may differ from the stored one only in
    :data:`RESUMABLE_FIELDS`); see also :func:`resume`.
    """
    from . import checkpoint as ckpt
    from . import io

    if resume and out is None:
        raise ValueError("resume=True needs the run's output directory as out")
    sim = prepare(scene)
    t_end = float(scene.run.t_end if t_end is None else t_end)
    interval = float(scene.run.output_interval)
    toml = scene_to_toml(scene)
    state, particles, params, config = sim.state, sim.particles, sim.params, sim.config
    digest = ckpt.particles_digest(particles)
    tally = ckpt.Tally()
    n_frames, next_out = 0, interval
    if resume:
        stored = ckpt.load(out)
        _check_resumable(scene, stored, digest, t_end, out)
        state, tally, n_frames, next_out = stored.state, stored.tally, stored.frames, stored.next_output
        tally.resumes += 1
        config = dataclasses.replace(
            config,
            neighbours=config.neighbours._replace(row_capacity=stored.row_capacity, capacity=stored.capacity),
        )
        try:
            writer = io.RunWriter.reopen(out, toml, n_frames)
        except (OSError, KeyError) as err:
            raise ckpt.CheckpointError(f"cannot resume {out}: its frames do not match the checkpoint ({err})") from err
    else:
        writer = io.RunWriter(out, toml) if out is not None else None
    frames: list[Frame] = []
    probes = wave_probes(scene, sim.layout, sim.particles.medium)
    medium = host_medium(scene, sim.particles.medium)

    def emit(st, index):
        fr = frame_of(st, particles, medium)
        keep(fr)
        if writer is not None:
            writer.write_frame(index, fr)
            if probes is not None:
                write_probe_tables(writer.directory, probes)

    def keep(fr):
        if keep_frames:
            frames.append(fr)
        if probes is not None:
            probes.record(fr.time, fr.position, fr.kind)

    if resume:
        stored_run = io.read_run(out)
        for i in range(n_frames + 1):
            keep(Frame(**{k: v for k, v in stored_run.frame(i).items() if k in Frame._fields}))
    else:
        emit(state, n_frames)
    summary: dict[str, Any] = {
        "scene": scene.name,
        "family": scene.family,
        "status": "running",
        "n_fluid": sim.layout.n_fluid,
        "n_boundary": sim.layout.n_boundary,
        "geometry_built": sim.layout.built or {},
        "dp": scene.numerics.dp,
        "h": smoothing_length(scene),
        "dtype": scene.dtype,
        "t_end": t_end,
        "device": str(jax.devices()[0]),
    }
    summary |= wave_summary(scene, sim.layout)
    summary |= porous_summary(scene, sim.layout)
    bar = Progress(t_end, progress, start_time=float(state.time), start_steps=tally.steps)
    start = _time.perf_counter()
    last_checkpoint = start

    def totals() -> dict:
        return _totals(tally, _time.perf_counter() - start, config)

    def save_checkpoint() -> None:
        nonlocal last_checkpoint
        snapshot = dataclasses.replace(tally, wall_before=tally.wall_before + _time.perf_counter() - start)
        spec = config.neighbours
        ckpt.save(
            out,
            ckpt.Checkpoint(toml, state, snapshot, n_frames, next_out, spec.row_capacity, spec.capacity, digest),
        )
        last_checkpoint = _time.perf_counter()

    with _Signals(enabled=writer is not None) as signals:
        try:
            while t_end - float(state.time) > 1e-12:
                t_stop = min(next_out, t_end)
                advance, seconds = compiled_advance(
                    config, state, particles, params, t_stop, scene.numerics.chunk_steps
                )
                tally.compile_time += seconds
                new_state, stats = advance(state, particles, params, t_stop, scene.numerics.chunk_steps)
                flags = int(stats.flags)
                tally.add(stats)
                state = new_state
                # Other flags raised by an overflowing step may be its consequence
                # (a truncated list): the step was not committed and is redone.
                if flags & int(Flag.NEIGHBOUR_OVERFLOW):
                    config = dataclasses.replace(config, neighbours=neighbours.grow(config.neighbours))
                    tally.reallocations += 1
                    continue
                if flags:
                    bar.close()
                    n_frames += 1
                    emit(state, n_frames)
                    cause = describe_flags(flags)
                    if flags & int(Flag.LEFT_DOMAIN):
                        where = escaped_particles(state, config, scene)
                        cause += f" ({where})" if where else ""
                    summary.update(totals())
                    summary["status"] = f"failed: {cause}"
                    if probes is not None:
                        summary.update(probes.summary())
                    summary["failed_step"] = int(state.step) + 1
                    summary["failed_time_s"] = float(state.time)
                    if writer is not None:
                        writer.write_summary(summary)
                    raise SimulationError(
                        f"step {int(state.step) + 1} at t = {float(state.time):.6g} s failed: {cause}. "
                        f"The last good frame (t = {float(state.time):.6g} s) was written"
                        + (f" to {writer.directory}" if writer is not None else "")
                        + ".",
                        summary,
                    )
                if float(state.time) >= next_out - 1e-12:
                    n_frames += 1
                    emit(state, n_frames)
                    next_out = interval * (n_frames + 1)
                bar.update(float(state.time), tally.steps)
                due = _time.perf_counter() - last_checkpoint >= scene.run.checkpoint_interval
                if writer is not None and (due or signals.received is not None):
                    save_checkpoint()
                if signals.received is not None:
                    bar.close()
                    name = signal.Signals(signals.received).name
                    summary.update(totals())
                    summary["status"] = "interrupted"
                    summary["interrupted_by"] = name
                    summary["interrupted_time_s"] = float(state.time)
                    summary["frames"] = n_frames + 1
                    if probes is not None:
                        summary.update(probes.summary())
                    writer.write_summary(summary)
                    raise RunInterrupted(
                        f"{name} at t = {float(state.time):.6g} s (step {int(state.step)}): checkpoint and "
                        f"{n_frames + 1} frames written to {writer.directory}; continue with "
                        f"isph-jax run --resume {writer.directory}",
                        summary,
                        int(signals.received),
                        writer.directory,
                    )
        finally:
            bar.close()
    summary.update(totals())
    summary["status"] = "ok"
    summary["frames"] = n_frames + 1
    if probes is not None:
        summary.update(probes.summary())
        reference = solid_runup_reference(scene, summary)
        if reference is not None and summary.get("runup_over_h0") is not None:
            summary["solid_runup_over_h0"], summary["runup_ratio_reference"] = reference
            summary["runup_ratio"] = summary["runup_over_h0"] / reference[0]
    if writer is not None:
        save_checkpoint()
        writer.write_summary(summary)
    return RunResult(scene, state, frames, summary, None if writer is None else writer.directory)


def resume(
    directory: str | Path, overrides: dict | None = None, progress: bool = False, keep_frames: bool = True
) -> RunResult:
    """Continue the run in ``directory`` from its checkpoint (an interrupted run, or a finished one to extend).

    ``overrides`` may change only :data:`RESUMABLE_FIELDS`, e.g.
    ``{"run.t_end": 3.0}`` to run a finished run further.
    """
    import tomllib

    from . import checkpoint as ckpt
    from .scene import load_scene

    stored = ckpt.load(directory)
    scene = load_scene(tomllib.loads(stored.scene_toml), overrides or {})
    return run(scene, out=directory, progress=progress, keep_frames=keep_frames, resume=True)


def _check_resumable(scene: Scene, stored, digest: str, t_end: float, out) -> None:
    """Raise :class:`~isph_jax.checkpoint.CheckpointError` unless ``scene`` can continue ``stored``."""
    import tomllib

    from .checkpoint import CheckpointError

    def flat(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from flat(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}", v

    old = dict(flat(tomllib.loads(stored.scene_toml)))
    new = dict(flat(scene.to_dict()))
    changed = sorted(k for k in old.keys() | new.keys() if old.get(k) != new.get(k) and k not in RESUMABLE_FIELDS)
    if changed:
        lines = [f"  {k} = {new.get(k)!r} (checkpoint: {old.get(k)!r})" for k in changed]
        raise CheckpointError(
            f"cannot resume {out}: the scene differs from the checkpoint's in fields a resumed run must keep "
            f"(only {', '.join(RESUMABLE_FIELDS)} may change):\n" + "\n".join(lines)
        )
    if digest != stored.particles_digest:
        raise CheckpointError(
            f"cannot resume {out}: the scene builds other particles than the checkpoint's "
            "(written by another version of isph-jax?); start the run again"
        )
    now = float(stored.state.time)
    if t_end < now - 1e-12:
        raise CheckpointError(f"cannot resume {out}: run.t_end = {t_end:g} s is before the checkpoint's t = {now:g} s")


def escaped_particles(state: State, config: StepConfig, scene: Scene, show: int = 3) -> str:
    """Which particles of ``state`` lie outside the neighbour grid, where and how fast, with a hint."""
    spec = config.neighbours
    r, u = np.asarray(state.position), np.asarray(state.velocity)
    lo = np.asarray(spec.origin)
    hi = lo + np.asarray(spec.cell_size) * np.asarray(spec.shape)
    out = np.flatnonzero(np.any((r < lo) | (r >= hi), axis=1))
    if not len(out):
        return ""
    sides = {
        "left": r[out, 0] < lo[0],
        "right": r[out, 0] >= hi[0],
        "bottom": r[out, 1] < lo[1],
        "top": r[out, 1] >= hi[1],
    }
    parts = []
    for k, i in enumerate(out[:show]):
        side = next(name for name, crossed in sides.items() if crossed[k])
        parts.append(
            f"particle {i} at x = {r[i, 0]:.4g} m, z = {r[i, 1]:.4g} m moving at ({u[i, 0]:.3g}, {u[i, 1]:.3g}) m/s through the {side} of the domain"
        )
    text = (
        f"{len(out)} outside the domain x in [{lo[0]:.4g}, {hi[0]:.4g}] m, z in [{lo[1]:.4g}, {hi[1]:.4g}] m: "
        + "; ".join(parts)
    )
    leaving = sides["right"] | sides["top"]
    thrown = False
    if "flume_length" in scene.geometry and leaving.any():
        # No water of the wave moves faster than the tip of a dam-break surge of its whole depth,
        # 2 sqrt(g (h0 + H)): a particle leaving faster was thrown by the computation.
        H, h0 = wave_of(scene)
        swash = 2.0 * np.sqrt(np.linalg.norm(scene.physics.gravity) * (h0 + H))
        speed = np.linalg.norm(u[out[leaving]], axis=1).max()
        thrown = speed > swash
    if thrown:
        text += (
            f"; faster than any water of this wave runs ({speed:.3g} m/s against 2 sqrt(g (h0 + H)) = "
            f"{swash:.3g} m/s): the flow went unstable rather than "
            + ("over the end of the flume" if sides["right"].any() else "into a splash")
        )
    elif "flume_length" in scene.geometry and sides["right"].any():
        text += "; the water ran over the end of the flume: lengthen geometry.flume_length"
    elif sides["top"].any():
        text += "; a splash flew above the domain"
    return text


def wave_summary(scene: Scene, layout: Layout) -> dict:
    """The wave and beach of a flume scene and the runup laws' predictions (empty for other scenes)."""
    H, h0 = wave_of(scene)
    if not h0:
        return {}
    out: dict[str, Any] = {"H": H, "h0": h0, "H_over_h0": H / h0, "generation": scene.wave.generation}
    beach = layout.beach
    if beach is not None:
        from . import runup

        out["slope_cot"] = beach.slope_cot
        out["breaking_expected"] = bool(runup.breaks(H / h0, beach.slope_cot))
        out["breaking_threshold_H_over_h0"] = float(runup.breaking_threshold(beach.slope_cot))
        out["laws_runup_over_h0"] = runup.law_predictions(H / h0, beach.slope_cot)
    return out


def porous_summary(scene: Scene, layout: Layout) -> dict:
    """The porous medium of a scene (empty without one): permeability, porosity, layer offset."""
    if layout.porous is None:
        return {}
    out: dict[str, Any] = {
        "permeability": permeability_of(scene),
        "porosity": scene.porous.porosity,
        "n_porous": len(layout.porous.particles),
        "drag_weight": scene.porous.drag_weight,
    }
    if scene.porous.grain_diameter > 0:
        out["grain_diameter"] = scene.porous.grain_diameter
    if "layer_offset" in scene.geometry:
        out["layer_offset"] = scene.geometry.layer_offset
    return out


def solid_runup_reference(scene: Scene, summary: dict) -> tuple[float, str] | None:
    """``(Rs/h0, source)`` for ``runup_ratio = R/Rs`` of a permeable beach, or None.

    The scene's ``porous.solid_runup_over_h0`` when given (a solid run of the
    same wave), else the solid-slope law of the wave's regime: Li & Raichlen
    non-breaking; breaking, Synolakis on 1:20 and Hughes otherwise.
    """
    if "solid_runup_over_h0" not in scene.porous or "laws_runup_over_h0" not in summary:
        return None
    given = scene.porous.solid_runup_over_h0
    if given > 0:
        return given, "porous.solid_runup_over_h0"
    laws = summary["laws_runup_over_h0"]
    for key in ("li_raichlen", "synolakis_breaking", "hughes_breaking"):
        if key in laws:
            return laws[key], key
    return None


def wave_probes(scene: Scene, layout: Layout, medium: Medium | None = None):
    """The runup and gauge recorder of a flume scene, or None (``medium``: the scene's porous medium)."""
    if layout.still_depth is None:
        return None
    from .runup import WaveProbes, incident_windows

    nu = scene.numerics
    beach = layout.beach
    bed = beach.bed if beach is not None else (lambda x: 0.0)
    H, h0 = wave_of(scene)
    until = None
    if H > 0:
        reflector = beach.toe_x if beach is not None else layout.built["flume_length"]
        g = float(np.linalg.norm(scene.physics.gravity))
        until = incident_windows(scene.wave.gauges, H, h0, g, reflector, layout.built.get("crest_x"))
    return WaveProbes(
        beach,
        scene.wave.gauges,
        bed,
        nu.dp,
        smoothing_length(scene),
        lattice_kernel_sum(nu.dp / smoothing_length(scene), nu.lattice),
        layout.still_depth,
        layout.bounds[1][1],
        host_medium(scene, medium),
        until,
    )


def host_medium(scene: Scene, medium: Medium | None):
    """The scene's porous medium for measurements on the host, or None."""
    if medium is None:
        return None
    return porosity.HostMedium(medium, scene.porous.porosity, smoothing_length(scene), scene.numerics.dp)


def write_probe_tables(directory: Path, probes) -> None:
    """``runup.csv`` and ``gauges.csv`` of the frames recorded so far."""
    from . import io

    if probes.beach is not None:
        io.write_csv(directory / "runup.csv", ["time_s", "runup_m"], probes.runup_rows())
    if probes.gauges:
        io.write_csv(directory / "gauges.csv", probes.gauge_header(), probes.gauge_rows())


def _totals(tally, wall: float, config: StepConfig) -> dict:
    """The step statistics of ``summary.json``; ``wall``: seconds of this session."""
    steps = tally.steps
    out = {
        "steps": steps,
        "wall_time_s": tally.wall_before + wall,
        "compile_time_s": tally.compile_time,
        "max_ppe_residual": tally.max_residual,
        "mean_ppe_residual": tally.sum_residual / steps if steps else 0.0,
        "min_dt": tally.min_dt if steps else None,
        "max_dt": tally.max_dt if steps else None,
        "neighbour_capacity": config.neighbours.capacity,
        "neighbour_reallocations": tally.reallocations,
    }
    if tally.resumes:
        out["resumes"] = tally.resumes
    return out
