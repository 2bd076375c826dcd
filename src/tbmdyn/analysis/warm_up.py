"""Compile the numba kernels into numba's on-disk cache ahead of use, in parallel processes.

Every kernel of tbmdyn is ``@njit(cache=True)``: the first call in a fresh installation compiles
it (seconds to a minute each on one core; ~4 CPU minutes for all of them) and stores the machine
code next to the sources (``__pycache__/*.nbi``, ``*.nbc``) or in ``NUMBA_CACHE_DIR``; later
processes load it in milliseconds. Several processes that need the same kernel at the same time
(test workers, sweep workers) each compile it. :func:`warm_up` instead runs small real
computations that go through every kernel once, so the signatures compiled are the ones the
program uses (float64 C arrays, the readonly arrays of the mesh wave, the literal flags), and
:func:`warm_up_parallel` splits those computations between processes.

Nothing here changes a result: each job is an ordinary short run whose output is discarded.

Run as ``python -m tbmdyn.analysis.warm_up [--part I/N]`` (exit status 0 when every job ran).
"""

from __future__ import annotations

import functools
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from tbmdyn.model.tbm import TBMModel

__all__ = ["JOBS", "USAGE", "WarmUpJob", "jobs_of_part", "start_parts", "warm_up", "warm_up_parallel"]


def _machine(overrides: Sequence[str] = ()) -> TBMModel:
    from tbmdyn.excitation.loads import make_loads
    from tbmdyn.machine.loader import load_machine
    from tbmdyn.model.tbm import build_tbm

    machine = load_machine(overrides=list(overrides))
    # as tbmdyn.build: a bearing with roller geometry is linearized at the loads' mean thrust
    thrust = None if machine.ring.bearing_rollers is None else float(make_loads(machine).mean_loads().resultants[0])
    return build_tbm(machine, mean_thrust=thrust)


def _linear() -> None:
    """The linear Newmark kernel with the cutting loads (excitation kernels), the filtered output
    (FIR) and the link loads, as ``tbmdyn simulate`` runs them."""
    from tbmdyn.analysis.forcing import generalized_rows
    from tbmdyn.analysis.response import simulate_model
    from tbmdyn.excitation.loads import make_loads

    tbm = _machine()
    solver = tbm.machine.solver
    simulate_model(tbm, duration=0.01, dt=solver.dt, seed=1, output_every=solver.output_every,
                   save_links=["*"], save_accelerations=True)
    loads = make_loads(tbm.machine)
    t = np.linspace(0.0, 0.01, 5)
    loads.fluctuation.factors(t)  # the factors at given times
    # the force rows from body loads (measured load series, runs that keep the forces); the cutting
    # loads' own force rows come from the load kernel, so the simulation above does not reach it
    zeros = np.zeros(len(tbm.dofs))
    generalized_rows(tbm, loads.body_loads(t), zeros, zeros)


def _exponential() -> None:
    """The exponential scheme's kernels."""
    from tbmdyn.analysis.response import simulate_model

    tbm = _machine(["solver.scheme=exponential"])
    solver = tbm.machine.solver
    simulate_model(tbm, duration=0.01, dt=solver.dt, seed=1, output_every=solver.output_every,
                   save_links=["*"])


def _seeds() -> None:
    """The kernel of several load realisations integrated together."""
    from tbmdyn.analysis.response import simulate_seeds

    tbm = _machine()
    solver = tbm.machine.solver
    for product in ("exact", "blas"):
        simulate_seeds(tbm, [1, 2], duration=0.01, dt=solver.dt, output_every=solver.output_every, product=product)
    # a block wide enough for the column kernel (seeds.COLUMNS_FROM), which runs when no step is kept
    # for the filter: every step kept
    simulate_seeds(tbm, list(range(1, 49)), duration=0.002, dt=solver.dt, output_every=1)


def _sparse() -> None:
    """The sparse-LU Newmark path (large banded machines), on a 2-inertia chain with one mesh."""
    from tbmdyn.analysis.newmark import MeshVariation
    from tbmdyn.analysis.newmark.sparse import integrate_sparse

    M, K = np.eye(2), np.array([[2e6, -1e6], [-1e6, 1e6]])
    mesh = MeshVariation.rectangular(np.array([[0.1, 0.3]]), np.array([4e8]), frequency_hz=37.3,
                                     contact_ratio=1.55, ratio_low_high=0.6, preload=np.array([2e-5]),
                                     te_amplitude=1e-6)
    f = np.ones((11, 2))
    for store in (False, True):
        integrate_sparse(M, 1e-3 * K, K, f, 2e-4, 10, mesh=mesh, output_every=2, store_acceleration=store)


def _nonlinear() -> None:
    """The backlash kernels, modal and physical, through a jam of the default machine."""
    from tbmdyn.analysis.nonlinear.events import parse_event
    from tbmdyn.analysis.nonlinear.scenario import simulate_event

    tbm = _machine()
    simulate_event(tbm, parse_event("jam:time=0.002,ramp=0.002"), duration=0.004)
    simulate_event(tbm, parse_event("jam:time=0.002,ramp=0.002,slip_torque=55e3"), duration=0.004)


def _nonlinear_physical() -> None:
    """The physical-coordinate backlash kernel (non-classical damping)."""
    from tbmdyn.analysis.newmark import MeshVariation
    from tbmdyn.analysis.nonlinear import integrate_nonlinear

    M, K = np.eye(2), np.array([[2e6, -1e6], [-1e6, 1e6]])
    mesh = MeshVariation.rectangular(np.array([[0.1, 0.3]]), np.array([4e8]), frequency_hz=90.0,
                                     contact_ratio=1.6, ratio_low_high=0.6, preload=np.array([2e-6]))
    f = np.zeros((11, 2))
    f[:, 0] = 1e4 * np.sin(np.arange(11))
    K_base = K + mesh.vectors.T @ (mesh.k_mean[:, None] * mesh.vectors)
    for modal in (False, True):
        integrate_nonlinear(M, 1e-3 * K_base, K_base, f, 1e-4, 10, mesh=mesh, backlash=1e-6, modal=modal)


def _bearing(modal: bool) -> None:
    """The roller main bearing's kernels in modal (``modal=True``) or physical coordinates."""
    from tbmdyn.analysis.forcing import generalized_load
    from tbmdyn.analysis.nonlinear import integrate_nonlinear
    from tbmdyn.analysis.nonlinear.machine_run import TimeDomainSystem, cutting_force
    from tbmdyn.excitation.loads import make_loads

    tbm = _machine(["ring.bearing_model=roller"])
    s = TimeDomainSystem.build(tbm, generalized_load(tbm, make_loads(tbm.machine).mean_loads())[0])
    dt, steps = 1e-4, 4
    F = cutting_force(tbm, dt, s.f_static)(0, steps + 1)
    integrate_nonlinear(s.M, s.C, s.K, F, dt, steps, mesh=s.mesh, backlash=tbm.machine.drive.backlash,
                        bearing=s.bearing, modal=modal)


@dataclass(frozen=True)
class WarmUpJob:
    """One small computation that compiles a group of kernels.

    Attributes
    ----------
    name : str
        Short name (``linear``, ``bearing``...).
    run : callable
        The computation, no arguments; its result is discarded.
    cost : float
        Its compile time on a cold cache, CPU seconds (measured one job after the other, so the
        kernels shared with ``linear``, the cutting loads', count there), used to balance the parts.
    """

    name: str
    run: Callable[[], None]
    cost: float


JOBS: tuple[WarmUpJob, ...] = (
    WarmUpJob("linear", _linear, 11.7),
    WarmUpJob("exponential", _exponential, 12.5),
    WarmUpJob("seeds", _seeds, 8.2),
    WarmUpJob("sparse", _sparse, 3.1),
    WarmUpJob("nonlinear", _nonlinear, 19.0),
    WarmUpJob("nonlinear-physical", _nonlinear_physical, 21.7),
    WarmUpJob("bearing", functools.partial(_bearing, True), 18.9),
    WarmUpJob("bearing-physical", functools.partial(_bearing, False), 16.5),
)
"""Every job; together they compile every ``@njit(cache=True)`` kernel of tbmdyn."""


def jobs_of_part(part: int, parts: int) -> list[WarmUpJob]:
    """The jobs of part ``part`` (0-based) of ``parts``: greedy balance of :attr:`WarmUpJob.cost`,
    the costliest first, each to the lightest part so far (deterministic)."""
    if not 0 <= part < parts:
        raise ValueError(f"part must be in 0..{parts - 1}, got {part}")
    loads = [0.0] * parts
    chosen: list[list[WarmUpJob]] = [[] for _ in range(parts)]
    for job in sorted(JOBS, key=lambda j: -j.cost):
        i = loads.index(min(loads))
        loads[i] += job.cost
        chosen[i].append(job)
    return chosen[part]


def warm_up(jobs: Sequence[WarmUpJob] = JOBS) -> None:
    """Run ``jobs`` in this process, compiling (or loading from the cache) their kernels."""
    from tbmdyn.runtime import single_thread_blas

    single_thread_blas()
    for job in jobs:
        job.run()


def start_parts(processes: int = 2) -> list[subprocess.Popen]:
    """Start :data:`JOBS` split between ``processes`` child processes (``python -m
    tbmdyn.analysis.warm_up --part I/N``) and return them at once. Their stderr is this process's:
    a part that fails says why there."""
    return [subprocess.Popen([sys.executable, "-m", "tbmdyn.analysis.warm_up", "--part", f"{i}/{processes}"],
                             stdout=subprocess.DEVNULL)
            for i in range(processes)]


def warm_up_parallel(processes: int = 2, *, timeout: float = 1800.0) -> list[int]:
    """Run :data:`JOBS` split between ``processes`` child processes (:func:`start_parts`) and wait
    for them; returns their exit statuses (0: every job of that part ran). A failed part only
    costs the compile time later, at first use."""
    children = start_parts(processes)
    return [child.wait(timeout=timeout) for child in children]


USAGE = "usage: python -m tbmdyn.analysis.warm_up [--part I/N] (0 <= I < N)"


def _main(argv: Sequence[str]) -> int:
    """``[--part I/N]``: run part ``I`` of ``N`` (default all); a bad argument: the usage line on
    stderr, exit status 2."""
    part, parts = 0, 1
    try:
        if argv:
            if len(argv) != 2 or argv[0] != "--part":
                raise ValueError(argv)
            part, parts = (int(x) for x in argv[1].split("/"))
        jobs = jobs_of_part(part, parts)
    except ValueError:
        sys.stderr.write(USAGE + "\n")
        return 2
    warm_up(jobs)
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
