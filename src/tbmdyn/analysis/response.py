"""Time response of a machine (docs/model.md §7-§9): loads, drive control, mesh, Newmark, summary.

The motion is integrated about the static equilibrium ``x_s`` under the mean loads, so the large
static offset costs no digits: ``x = x_s + y``. The speed controller of each motor,
``T_m = T_m0 - c_e dtheta_m/dt - k_e theta_m`` (docs/model.md §7), is linear in the state and enters
exactly as a spring ``k_e`` and dashpot ``c_e`` from each motor to ground; ``T_m0`` balances the
mean load torque, so the rigid rotation does not drift. Rotational DOFs are vibration angles
relative to the rigid rotation at the set speed.

Results hold the total displacement ``x_s + y`` (m, rad) at the output steps. Machines with the
same loads (:func:`load_signature`: e.g. the points of a sweep over masses or stiffnesses) can be
integrated together by :func:`simulate_models`: the loads are generated once, the motions advance
in one batched kernel, and the results equal separate :func:`simulate_model` runs bitwise.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tbmdyn.analysis.forcing import generalized_load, generalized_rows, load_indices
from tbmdyn.analysis.link_data import LinkHistory, link_probe, select_link_loads
from tbmdyn.analysis.newmark import MeshVariation, NonFiniteResponse, integrate, integrate_batch, integrate_seeds
from tbmdyn.analysis.response_data import ResponseResult
from tbmdyn.analysis.setup_cache import CONTROLLED, ROW_BUFFERS
from tbmdyn.errors import InputError
from tbmdyn.files import result_or_interrupt
from tbmdyn.model.labels import motor_dofs
from tbmdyn.model.system import strain_energy_damping
from tbmdyn.model.tbm import TBMModel

STEPS_PER_MESH_PERIOD = 20
"""The coarsest step accepted without ``force_dt``: 20 steps per mesh period resolve the
rectangular stiffness wave's switching (its shortest plateau is (2 - contact ratio) periods)."""

MAX_OUTPUT_BYTES = 4 * 1024**3
"""Largest output kept in memory; beyond it, decimate with ``output_every``."""


@dataclass(frozen=True)
class DriveControl:
    """Per-motor speed-loop gains (N*m/rad, N*m*s/rad) and the balancing mean torque (N*m)."""

    stiffness: float
    damping: float
    mean_torque: float
    motor_dofs: tuple[int, ...]


def motor_indices(tbm: TBMModel) -> tuple[int, ...]:
    """Matrix indices of the motors' rotation DOFs (where the speed loop acts)."""
    return tuple(tbm.dofs.index(label) for label in motor_dofs(tbm.dofs))


def controlled_matrices(tbm: TBMModel, control: DriveControl) -> tuple[np.ndarray, np.ndarray]:
    """(C, K) with each motor's speed loop added as a spring and a dashpot to ground.

    With modal damping (docs/model.md §6) the damping is rebuilt on the undamped modes of the
    time-domain stiffness: each loop is a link to ground whose spring adds to the modes' strain
    energy and whose dashpot damps each mode by its modal projection, so the time-domain system
    stays classically damped. With link or Rayleigh damping the dashpots are added as they are.
    """
    mats = tbm.matrices
    C = mats.C.copy()
    K = mats.K.copy()
    for i in control.motor_dofs:
        K[i, i] += control.stiffness
        C[i, i] += control.damping
    if tbm.machine.damping.model == "modal":
        n, motors = len(tbm.dofs), list(control.motor_dofs)
        loops = np.zeros((len(motors), n))
        loops[np.arange(len(motors)), motors] = 1.0
        G = np.vstack([mats.G, loops])
        k = np.concatenate([mats.k, np.full(len(motors), control.stiffness)])
        ratio = np.concatenate([mats.ratio, np.zeros(len(motors))])
        c = np.concatenate([np.zeros(len(mats.k)), np.full(len(motors), control.damping)])
        C = strain_energy_damping(mats.M, K, G, k, ratio, c).C
    return C, K


def kept_controlled_matrices(tbm: TBMModel, control: DriveControl) -> tuple[np.ndarray, np.ndarray]:
    """:func:`controlled_matrices` as read-only arrays, made once per model matrices, damping model
    and loop gains (what it reads) and kept while the matrices live
    (:data:`tbmdyn.analysis.setup_cache.CONTROLLED`): the cases of a sweep that share the base's
    model share them."""
    key = (tbm.machine.damping.model, float(control.stiffness).hex(), float(control.damping).hex(),
           tuple(int(i) for i in control.motor_dofs))

    def make() -> tuple[np.ndarray, np.ndarray]:
        C, K = controlled_matrices(tbm, control)
        C.setflags(write=False)
        K.setflags(write=False)
        return C, K

    return CONTROLLED.get(tbm.matrices, key, make)


def speed_loop_matrices(tbm: TBMModel) -> tuple[np.ndarray, np.ndarray]:
    """(C, K) of the time-domain model: the machine's with the motors' speed loops."""
    d = tbm.derived
    return controlled_matrices(tbm, DriveControl(d.speed_loop_stiffness, d.speed_loop_damping, 0.0,
                                                 motor_indices(tbm)))


def balancing_torque(tbm: TBMModel, mean_load: np.ndarray) -> float:
    """Per-motor torque making the mean load do no work on the rigid drive rotation."""
    r = tbm.rigid_rotation_shape()
    motors = motor_indices(tbm)
    return -float(r @ mean_load) / float(sum(r[i] for i in motors))


def check_meshes_in_compression(tbm: TBMModel, x: np.ndarray) -> None:
    """Refuse a static state in which a gear mesh is pulled (its deflection ``g_j . x`` <= 0).

    The teeth can only push: a mesh in tension means the line of action points against the
    drive direction (``drive.line_of_action``) for the load's torque (docs/model.md §4).
    """
    p = tbm.mesh_vectors @ x
    if len(p) and np.any(p <= 0.0):
        j = int(np.argmin(p))
        raise InputError(f"the gear meshes are in tension under the mean load (mesh {j + 1}: {p[j] * 1e6:.1f} um): "
                         f"the line of action points against the drive; use the other sign", key="drive.line_of_action")


def check_step(tbm: TBMModel, dt: float, *, force_dt: bool = False) -> None:
    """Refuse a dt that cannot resolve the mesh period (unless forced)."""
    if not dt > 0:
        raise InputError(f"dt must be > 0, got {dt:g}", key="solver.dt")
    f_m = tbm.derived.mesh_frequency_hz
    limit = 1.0 / (STEPS_PER_MESH_PERIOD * f_m)
    if dt > limit and not force_dt and tbm.machine.drive.mesh_model == "time-varying":
        raise InputError(f"dt = {dt:g} s does not resolve the mesh period {1 / f_m:.4g} s: use dt <= {limit:.3g} s "
                         f"({STEPS_PER_MESH_PERIOD} steps per period) or --force-dt", key="solver.dt")


LOAD_CUTTERHEAD_FIELDS = ("diameter", "split_count", "split_azimuths_deg", "split_radius")
"""The cutterhead fields the load generator (:mod:`tbmdyn.excitation`) reads: the cutter layout,
the face zones' extent and the split sectors. The masses and link stiffnesses do not enter."""


def load_signature(tbm: TBMModel, seed: int | None = None) -> dict[str, Any]:
    """What the time-domain loads of ``tbm`` and a shared integration depend on, as plain data
    (JSON-serializable; ``seed``, if given, replaces the machine's load seed).

    Two machines with equal signatures have bitwise the same cutting loads on the same DOFs, so
    :func:`simulate_models` can integrate them together: the ``loads`` section (the seed
    included), the ``operation`` section, the cutterhead fields of :data:`LOAD_CUTTERHEAD_FIELDS`,
    the DOF labels, and the solver's Newmark ``beta`` and ``gamma`` (one set of integration
    constants per batch). Everything else (masses, stiffnesses, damping, the drive and its
    meshes, ``solver.start``) may differ.
    """
    machine = _with_seed(tbm, seed).machine
    sig: dict[str, Any] = {"loads": machine.loads.model_dump(mode="json"),
                           "operation": machine.operation.model_dump(mode="json")}
    sig.update({f"cutterhead.{f}": getattr(machine.cutterhead, f) for f in LOAD_CUTTERHEAD_FIELDS})
    sig.update({"dofs": list(tbm.dofs), "solver.beta": machine.solver.beta, "solver.gamma": machine.solver.gamma,
                "solver.output_filter": machine.solver.output_filter, "solver.scheme": machine.solver.scheme})
    return sig


def _with_seed(tbm: TBMModel, seed: int | None) -> TBMModel:
    """``tbm`` with load seed ``seed`` (a copy of its machine; ``tbm`` itself if it has it already)."""
    if seed is None or int(tbm.machine.loads.seed) == int(seed):
        return tbm
    machine = tbm.machine.model_copy(deep=True)
    machine.loads.seed = int(seed)
    return dataclasses.replace(tbm, machine=machine)


def simulate_model(tbm: TBMModel, *, duration: float, dt: float, seed: int | None = None,
                   output_every: int = 1, save_forces: bool = False, force_dt: bool = False,
                   on_progress: Callable[[int, int], None] | None = None,
                   chunk_steps: int = 65536, save_links: Sequence[str] | None = None,
                   save_accelerations: bool = False) -> ResponseResult:
    """Integrate the compiled machine ``tbm`` through its loads for ``duration`` seconds.

    ``save_links``: patterns of the named link loads to record (``["*"]`` or ``[]``: all;
    :mod:`tbmdyn.model.link_loads`), None: none. ``save_accelerations``: keep the accelerations
    (thinned or filtered as the displacements).
    """
    return _simulate([tbm], duration=duration, dt=dt, seed=seed, output_every=output_every,
                     save_forces=save_forces, force_dt=force_dt, on_progress=on_progress,
                     chunk_steps=chunk_steps, save_links=save_links, save_accelerations=save_accelerations)[0]


def simulate_models(tbms: Sequence[TBMModel], *, duration: float, dt: float, seed: int | None = None,
                    output_every: int = 1, save_forces: bool = False, force_dt: bool = False,
                    on_progress: Callable[[int, int], None] | None = None,
                    chunk_steps: int = 65536, save_links: Sequence[str] | None = None,
                    save_accelerations: bool = False) -> list[ResponseResult]:
    """:func:`simulate_model` for several machines with the same loads, integrated together.

    The machines must have equal :func:`load_signature` (after ``seed``, if given, replaces each
    machine's load seed): they may differ in masses, stiffnesses, damping and drive, not in what
    makes the loads. The loads are generated once, every machine's motion is integrated in one
    batched kernel (:func:`tbmdyn.analysis.newmark.integrate_batch`), and the results equal
    separate :func:`simulate_model` calls bitwise. A failure of one machine (non-finite
    response) fails the call, naming the machine by its index.

    Raises:
        ValueError: no machines, or machines whose loads differ (the differing items named).
        InputError: as :func:`simulate_model`.
    """
    tbms = list(tbms)
    if not tbms:
        raise ValueError("simulate_models: needs at least one machine")
    ref = load_signature(tbms[0], seed)
    for i, t in enumerate(tbms[1:], start=1):
        sig = load_signature(t, seed)
        differ = [k for k in ref if sig[k] != ref[k]]
        if differ:
            raise ValueError(f"simulate_models: machine {i} does not have the loads of machine 0 (differs in "
                             f"{', '.join(differ)}); run it with simulate_model")
    return _simulate(tbms, duration=duration, dt=dt, seed=seed, output_every=output_every,
                     save_forces=save_forces, force_dt=force_dt, on_progress=on_progress,
                     chunk_steps=chunk_steps, save_links=save_links, save_accelerations=save_accelerations)


def simulate_seeds(tbm: TBMModel, seeds: Sequence[int], *, duration: float, dt: float, output_every: int = 1,
                   save_forces: bool = False, force_dt: bool = False,
                   on_progress: Callable[[int, int], None] | None = None, chunk_steps: int = 65536,
                   save_links: Sequence[str] | None = None, save_accelerations: bool = False,
                   product: str = "exact") -> list[ResponseResult]:
    """:func:`simulate_model` of one machine for each load seed in ``seeds``, integrated together.

    The realisations share the machine, its static state and contact-state schedule (the mean
    loads do not depend on the seed); their loads are generated seed by seed and their motions
    advance in one kernel (:func:`tbmdyn.analysis.newmark.integrate_seeds`), each step one
    matrix-matrix product over the realisations. ``product``: that function's (``"exact"``, the
    default: bitwise the separate runs; ``"blas"``: faster from about 32 seeds on, equal to
    rounding, ~1e-11 of the record).
    """
    from tbmdyn.excitation.loads import make_loads

    seeds = [int(s) for s in seeds]
    if not seeds:
        raise InputError("needs at least one seed", key="seeds")
    if tbm.machine.solver.scheme != "newmark":  # the shared product is Newmark's: one run per seed
        return [simulate_model(tbm, duration=duration, dt=dt, seed=s, output_every=output_every,
                               save_forces=save_forces, force_dt=force_dt, on_progress=on_progress,
                               chunk_steps=chunk_steps, save_links=save_links,
                               save_accelerations=save_accelerations) for s in seeds]
    check_step(tbm, dt, force_dt=force_dt)
    if not duration > 0:
        raise InputError(f"duration must be > 0, got {duration:g}", key="solver.duration")
    if output_every < 1:
        raise InputError("must be >= 1", key="output_every")
    n_steps = round(duration / dt)
    n = len(tbm.dofs)
    check_output_size(n * len(seeds), duration, dt, output_every, save_forces)  # all realisations together
    n_out = n_steps // output_every + 1
    tbms = [_with_seed(tbm, s) for s in seeds]
    gens = [make_loads(t.machine) for t in tbms]
    mean_loads = gens[0].mean_loads()
    run = _Run.setup(tbms[0], mean_loads)
    for s, g in zip(seeds[1:], gens[1:], strict=True):  # one static state for all (checked, not assumed)
        if not np.array_equal(generalized_load(tbm, g.mean_loads())[0], generalized_load(tbm, mean_loads)[0]):
            raise InputError(f"seed {s}: its mean loads differ from seed {seeds[0]}'s; run it on its own",
                             key="seeds")
    links = None if save_links is None else select_link_loads(run.tbm, save_links)
    probe = None if links is None else link_probe(run.tbm, links, run.x_s)
    keep_loads = np.empty((len(seeds), n_out, 6))
    keep_force = np.empty((len(seeds), n_out, n)) if save_forces else None

    def force(i_start: int, i_stop: int) -> np.ndarray:
        t = np.arange(i_start, i_stop) * dt
        rows = np.arange(i_start, i_stop)
        kept = rows % output_every == 0
        out_rows = rows[kept] // output_every
        out = np.empty((len(seeds), i_stop - i_start, n))
        for b, gen in enumerate(gens):
            bl = gen.body_loads(t)
            g = generalized_load(tbms[b], bl)
            keep_loads[b, out_rows] = bl.resultants[kept]
            g += run.motor_u
            if keep_force is not None:
                keep_force[b, out_rows] = g[kept]
            g -= run.f_static
            out[b] = g
        return out

    solver = tbm.machine.solver
    with _Prefetched(force, n_steps + 1) as force:  # on an exception: not waited for
        try:
            res = integrate_seeds(run.tbm.matrices.M, run.C, run.K, force, dt, n_steps, count=len(seeds), mesh=run.mesh,
                                  beta=solver.beta, gamma=solver.gamma, x0=run.y0, output_every=output_every,
                                  chunk_steps=chunk_steps, on_chunk=on_progress, output_filter=solver.output_filter,
                                  store_acceleration=save_accelerations, links=probe, product=product)
        except NonFiniteResponse as exc:
            raise InputError(f"seed {seeds[exc.system or 0]}: the response became non-finite at "
                             f"{tbm.dofs[exc.dof_index]} at t = {exc.time:.6g} s (unstable parameters or step)",
                             key="solver") from None
        except ValueError as exc:
            raise InputError(str(exc), key="solver") from None
    return [_result(t, run, rb, dt, output_every, keep_loads[b], None if keep_force is None else keep_force[b],
                    links, probe) for b, (t, rb) in enumerate(zip(tbms, res, strict=True))]


@dataclass
class _Run:
    """One machine's part of a simulation: its speed loops, static state and mesh variation."""

    tbm: TBMModel
    control: DriveControl
    motor_u: np.ndarray
    C: np.ndarray
    K: np.ndarray
    f_static: np.ndarray
    x_s: np.ndarray
    mesh: MeshVariation | None
    y0: np.ndarray

    @classmethod
    def setup(cls, tbm: TBMModel, mean_loads: Any) -> _Run:
        machine = tbm.machine
        n = len(tbm.dofs)
        mean_f = generalized_load(tbm, mean_loads)[0]
        motors = motor_indices(tbm)
        d = tbm.derived
        control = DriveControl(d.speed_loop_stiffness, d.speed_loop_damping, balancing_torque(tbm, mean_f), motors)
        motor_u = np.zeros(n)
        motor_u[list(motors)] = control.mean_torque
        C, K = kept_controlled_matrices(tbm, control)  # read-only, shared by the cases of one model
        f_static = mean_f + motor_u
        x_s = np.linalg.solve(K, f_static)
        check_meshes_in_compression(tbm, x_s)
        mesh = None
        if machine.drive.mesh_model == "time-varying" and len(tbm.mesh_links):
            mesh = MeshVariation.rectangular(
                tbm.mesh_vectors, tbm.mesh_stiffness, frequency_hz=d.mesh_frequency_hz,
                contact_ratio=d.contact_ratio, ratio_low_high=machine.drive.mesh_stiffness_ratio,
                phase=tbm.mesh_phases, preload=tbm.mesh_vectors @ x_s,
                te_amplitude=machine.drive.transmission_error)
        y0 = np.zeros(n) if machine.solver.start == "static" else -x_s
        return cls(tbm, control, motor_u, C, K, f_static, x_s, mesh, y0)


class _Prefetched:
    """A chunked force callable that computes the next chunk in a thread while the caller works.

    The integrator asks for rows ``[a, b)`` in order; after serving them, the rows ``[b, 2b - a)``
    are computed in the background (load generation and the numba Newmark kernel both release the
    GIL, so they overlap on two cores). The calls reach ``force`` in the same order as without
    prefetching, so the numbers are identical.
    """

    def __init__(self, force: Callable[[int, int], np.ndarray], total_rows: int):
        from concurrent.futures import ThreadPoolExecutor

        self._force = force
        self._total = total_rows
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tbmdyn-loads")
        self._pending: tuple[int, int, Any] | None = None

    def __call__(self, i_start: int, i_stop: int) -> np.ndarray:
        pending, self._pending = self._pending, None
        if pending is not None and pending[:2] == (i_start, i_stop):
            rows = result_or_interrupt(pending[2])
        else:
            if pending is not None:
                result_or_interrupt(pending[2])  # keep the call order of the wrapped force
            rows = self._force(i_start, i_stop)
        if i_stop < self._total:
            nxt = (i_stop, min(self._total, i_stop + (i_stop - i_start)))
            self._pending = (*nxt, self._pool.submit(self._force, *nxt))
        return rows

    def close(self) -> None:
        """Wait for the chunk in flight, then stop the thread."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def abandon(self) -> None:
        """Stop the thread without waiting for it: the caller is unwinding (an interrupt, a failure).
        Waiting could hang: an interrupt can leave a lock held (numba's compiler lock, an import
        lock) that the chunk in flight waits for."""
        self._pool.shutdown(wait=False, cancel_futures=True)

    def __enter__(self) -> _Prefetched:
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self.close()
        else:
            self.abandon()


def check_output_size(n_dofs: int, duration: float, dt: float, output_every: int, save_forces: bool = False) -> None:
    """Refuse a run whose output would exceed :data:`MAX_OUTPUT_BYTES` (before any work)."""
    n_steps = round(duration / dt)
    n_out = n_steps // output_every + 1
    arrays = (3 if save_forces else 2) + 4  # + the full-rate statistics per output block
    need = n_out * n_dofs * 8 * arrays
    if need > MAX_OUTPUT_BYTES:
        raise InputError(f"the output would take {need / 1024**3:.1f} GiB "
                         f"(limit {MAX_OUTPUT_BYTES / 1024**3:.0f} GiB): keep every N-th step, "
                         f"N >= {math.ceil(need / MAX_OUTPUT_BYTES) * output_every}",
                         key="output_every")


def _simulate(tbms: Sequence[TBMModel], *, duration: float, dt: float, seed: int | None, output_every: int,
              save_forces: bool, force_dt: bool, on_progress: Callable[[int, int], None] | None,
              chunk_steps: int, save_links: Sequence[str] | None = None,
              save_accelerations: bool = False) -> list[ResponseResult]:
    """Simulate machines whose loads are the same (checked by the callers): one load stream."""
    from tbmdyn.excitation.loads import CutterLoads, make_loads

    for tbm in tbms:
        check_step(tbm, dt, force_dt=force_dt)
    if not duration > 0:
        raise InputError(f"duration must be > 0, got {duration:g}", key="solver.duration")
    if output_every < 1:
        raise InputError("must be >= 1", key="output_every")
    n_steps = round(duration / dt)
    n = len(tbms[0].dofs)
    check_output_size(n, duration, dt, output_every, save_forces)
    n_out = n_steps // output_every + 1
    tbms = [_with_seed(t, seed) for t in tbms]
    loads = make_loads(tbms[0].machine)
    mean_loads = loads.mean_loads()
    runs = [_Run.setup(t, mean_loads) for t in tbms]
    link_sets = [None if save_links is None else select_link_loads(r.tbm, save_links) for r in runs]
    probes = [None if ls is None else link_probe(r.tbm, ls, r.x_s) for ls, r in zip(link_sets, runs, strict=True)]
    # one force for all when the per-machine constant terms agree, else one set of rows each
    shared = all(np.array_equal(r.motor_u, runs[0].motor_u) and np.array_equal(r.f_static, runs[0].f_static)
                 for r in runs)

    keep_loads = np.empty((n_out, 6))
    keep_force = [np.empty((n_out, n)) for _ in runs] if save_forces else None
    buffers: list[np.ndarray | None] = [None, None]  # the force rows of two chunks, reused
    resultants: list[np.ndarray | None] = [None, None]  # and their resultants (the placed path)
    placed = shared and keep_force is None and isinstance(loads, CutterLoads)  # rows made by the load kernel
    dofs = load_indices(tbms[0]) if placed else None
    buffer_rows = min(chunk_steps, n_steps + 1)

    def keep_resultants(i_start: int, i_stop: int, res: np.ndarray) -> None:
        keep_loads[-(-i_start // output_every):(i_stop - 1) // output_every + 1] = res[
            (-i_start) % output_every::output_every]  # the rows of the kept steps

    def force(i_start: int, i_stop: int) -> np.ndarray:
        t = np.arange(i_start, i_stop) * dt
        # chunk j's rows go to buffer j % 2: the integrator is done with chunk j - 2 once it
        # asks for chunk j - 1, the point at which chunk j is computed ahead (_Prefetched)
        slot = (i_start // chunk_steps) % 2
        if placed:  # the common case: the force rows straight from the load kernel, the same numbers
            if buffers[slot] is None:
                buffers[slot], resultants[slot] = ROW_BUFFERS.take((buffer_rows, n)), ROW_BUFFERS.take((buffer_rows, 6))
            loads.force_rows(t, *dofs, runs[0].motor_u, runs[0].f_static, out=buffers[slot],
                             resultants=resultants[slot])
            keep_resultants(i_start, i_stop, resultants[slot][:i_stop - i_start])
            return buffers[slot][:i_stop - i_start]
        bl = loads.body_loads(t)
        keep_resultants(i_start, i_stop, bl.resultants)
        if shared and keep_force is None:  # one pass, the same numbers
            if buffers[slot] is None:
                buffers[slot] = ROW_BUFFERS.take((buffer_rows, n))
            return generalized_rows(tbms[0], bl, runs[0].motor_u, runs[0].f_static, out=buffers[slot])
        g = generalized_load(tbms[0], bl)
        rows = np.arange(i_start, i_stop)
        kept = rows % output_every == 0
        out_rows = rows[kept] // output_every
        if shared:
            g += runs[0].motor_u
            rows_of = [g] * len(runs)
        else:
            rows_of = [g + r.motor_u for r in runs]
        if keep_force is not None:
            for b, f in enumerate(rows_of):
                keep_force[b][out_rows] = f[kept]
        if shared:
            g -= runs[0].f_static
            return g
        for f, r in zip(rows_of, runs, strict=True):
            f -= r.f_static
        return np.stack(rows_of)

    mach = [r.tbm.machine for r in runs]
    solver = mach[0].solver
    with _Prefetched(force, n_steps + 1) as force:  # on an exception: not waited for
        try:
            if len(runs) == 1:
                r = runs[0]
                res = [integrate(r.tbm.matrices.M, r.C, r.K, force, dt, n_steps, mesh=r.mesh, beta=solver.beta,
                                 gamma=solver.gamma, x0=r.y0, v0=np.zeros(n), output_every=output_every,
                                 chunk_steps=chunk_steps, on_chunk=on_progress, output_filter=solver.output_filter,
                                 store_acceleration=save_accelerations, links=probes[0], scheme=solver.scheme)]
            else:
                res = integrate_batch([(r.tbm.matrices.M, r.C, r.K, r.mesh, r.y0, np.zeros(n)) for r in runs], force,
                                      dt, n_steps, beta=solver.beta, gamma=solver.gamma, output_every=output_every,
                                      chunk_steps=chunk_steps, on_chunk=on_progress,
                                      output_filter=solver.output_filter, store_acceleration=save_accelerations,
                                      links=probes, scheme=solver.scheme)
        except NonFiniteResponse as exc:
            which = "" if exc.system is None else f"machine {exc.system}: "
            dofs = tbms[exc.system or 0].dofs
            raise InputError(f"{which}the response became non-finite at {dofs[exc.dof_index]} at t = {exc.time:.6g} s "
                             "(unstable parameters or step)", key="solver") from None
        except ValueError as exc:
            raise InputError(str(exc), key="solver") from None
    ROW_BUFFERS.give(buffers + resultants)  # done with (not after a failure: a chunk may be in flight)
    return [_result(r.tbm, r, rb, dt, output_every, keep_loads if b == 0 else keep_loads.copy(),
                    None if keep_force is None else keep_force[b], link_sets[b], probes[b])
            for b, (r, rb) in enumerate(zip(runs, res, strict=True))]


def _result(tbm: TBMModel, r: _Run, rb: Any, dt: float, output_every: int, loads: np.ndarray,
            force: np.ndarray | None, link_set: Any, probe: Any) -> ResponseResult:
    """One machine's (or realisation's) :class:`ResponseResult` from its integration result ``rb``."""
    from tbmdyn import __version__
    from tbmdyn.machine.describe import commented_toml

    machine = tbm.machine
    solver = machine.solver
    attrs = {"config_toml": commented_toml(machine), "seed": int(machine.loads.seed),
             "tbmdyn_version": __version__, "dt": dt, "output_every": output_every,
             "beta": solver.beta, "gamma": solver.gamma, "scheme": solver.scheme,
             "start": machine.solver.start,
             "mesh_model": machine.drive.mesh_model, "speed_rpm": machine.operation.speed_rpm,
             "motor_mean_torque_nm": r.control.mean_torque, "factorizations": rb.factorizations,
             "summary": "full-rate: every step after the transient", **rb.filter_attrs}
    if not rb.filter_attrs:
        attrs["output_filter"] = "none: every N-th step kept as it is" if output_every > 1 else "none"
    return ResponseResult(time=rb.time, dofs=tuple(tbm.dofs), displacement=rb.displacement + r.x_s,
                          velocity=rb.velocity, loads=loads, static=r.x_s, force=force, attrs=attrs,
                          block_stats=rb.block_stats, acceleration=rb.acceleration,
                          links=None if link_set is None else LinkHistory(
                              link_set.names, link_set.units, rb.link_forces, probe.offset, rb.link_stats))
