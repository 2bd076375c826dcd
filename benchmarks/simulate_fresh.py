"""Where the CPU time of ONE fresh ``tbmdyn simulate -o X --duration D`` goes, phase by phase.

Not a ``bench_*`` module: ``bench_simulate_command`` runs it as a child process
(``python benchmarks/simulate_fresh.py DURATION``), which prints one JSON line. Unlike
``simulate_phases.py`` (two runs in one process, the second warm), this is the command as a user
starts it, with its cold imports and its first dispatch of the cached numba kernels.

Order of the measurement: the interpreter's own start (CPU seconds of the process when this
script's first line runs), then the imports ``simulate`` needs (``tbmdyn.cli``, ``scipy.linalg``
and every module named in :data:`PHASES`, done up front so the phases below time work, not imports), then the
command through the typer app with each phase's function wrapped by a timer. A timer counts
*exclusive* time: a timed call inside another timed call (the numba cache load inside the first
kernel call) is taken out of the outer one. ``numba cached-kernel load`` wraps numba's
``Cache.load_overload`` (the index read, the target-context refresh on the first load, the
object code linking). "argument parsing and the rest" is the main thread's CPU of the run not in
any phase: typer's parsing (a pydantic ``TypeAdapter`` per option), the option checks, the
writer's imports in their thread while the kernel runs are not in it (other threads' CPU is in
``cpu_all_threads`` only).
"""

from __future__ import annotations

import resource

_START_CPU = sum(resource.getrusage(resource.RUSAGE_SELF)[:2])  # the interpreter's start, before any import here

import functools  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402

PHASES = [  # (module, attribute path, label); several entries may share a label
    ("tbmdyn.cli.run_commands", "machine_from_options", "machine load and validation"),
    ("tbmdyn.api", "build", "model build (matrices, modal damping)"),
    ("tbmdyn.api", "check_simulation", "option checks"),
    ("tbmdyn.excitation.loads", "make_loads", "load generation (main thread: set-up, mean loads)"),
    ("tbmdyn.excitation.loads", "CutterLoads.mean_loads", "load generation (main thread: set-up, mean loads)"),
    ("tbmdyn.analysis.response", "_Run.setup", "static state, time-domain C and K"),
    ("tbmdyn.analysis.newmark.packing", "SystemModel.chunk_terms", "contact schedule per chunk"),
    ("numba.core.caching", "Cache.load_overload", "numba cached-kernel load"),
    ("tbmdyn.analysis.newmark.driver", "newmark_chunk", "Newmark kernel"),
    ("tbmdyn.analysis.newmark.driver", "_integrate", "Newmark driver (buffers, statistics arrays, force checks)"),
    ("tbmdyn.excitation.loads", "CutterLoads.body_loads", "load generation (loads thread)"),
    ("tbmdyn.analysis.response", "generalized_rows", "load generation (loads thread)"),
    ("tbmdyn.analysis.newmark.decimate", "FirDecimator.push", "FIR decimation (FIR thread)"),
    ("tbmdyn.analysis.newmark.decimate", "FirDecimator.finish", "FIR decimation (FIR thread)"),
    ("tbmdyn.analysis.response", "_result", "result assembly"),
    ("tbmdyn.analysis.response_data", "ResponseResult.to_netcdf", "output write (main thread)"),
    ("tbmdyn.analysis.response_data", "ResponseResult.body_summary_table", "summary statistics"),
    ("tbmdyn.cli.run_commands", "print_summary", "printing the table"),
]
MAIN_THREAD_LABELS = ("loads thread", "FIR thread")  # labels with these words run beside the main thread

_local = threading.local()


def _wrap(acc: dict, owner: object, name: str, label: str) -> None:
    fn = getattr(owner, name)

    @functools.wraps(fn)
    def timed(*args, **kwargs):
        stack = getattr(_local, "stack", None)
        if stack is None:
            stack = _local.stack = []
        stack.append([0.0, 0.0])  # wall and CPU of the timed calls nested in this one
        w, c = time.perf_counter(), time.thread_time()
        try:
            return fn(*args, **kwargs)
        finally:
            cpu = time.thread_time() - c
            wall = time.perf_counter() - w
            nested = stack.pop()
            if stack:
                stack[-1][0] += wall
                stack[-1][1] += cpu
            entry = acc.setdefault(label, [0.0, 0.0, 0])
            entry[0] += wall - nested[0]
            entry[1] += cpu - nested[1]
            entry[2] += 1

    setattr(owner, name, timed)


def _install(acc: dict) -> None:
    for module, path, label in PHASES:
        owner = importlib.import_module(module)
        *parents, name = path.split(".")
        for p in parents:
            owner = getattr(owner, p, None)
        if owner is not None and getattr(owner, name, None) is not None:  # (older trees: skipped)
            _wrap(acc, owner, name, label)


def measure(duration: str) -> dict:
    """One fresh run of ``simulate`` with the phases timed: a JSON-able dict of CPU seconds."""
    from tbmdyn.runtime import single_thread_blas_env

    single_thread_blas_env()  # as tbmdyn.cli.main does before numpy loads
    c0 = time.process_time()
    t0 = time.perf_counter()
    import scipy.linalg  # noqa: F401 - numba's first cached kernel loads it (its BLAS check), else the model build

    from tbmdyn.cli import app

    acc: dict[str, list] = {}
    _install(acc)  # imports the phases' modules (numba comes with them)
    imports_cpu, imports_wall = time.process_time() - c0, time.perf_counter() - t0
    out = os.path.join(os.environ.get("TMPDIR", "/tmp"), f"tbmdyn-fresh-{os.getpid()}.nc")
    stdout, sys.stdout = sys.stdout, open(os.devnull, "w")  # noqa: SIM115 - restored below
    c1, m1, t1 = time.process_time(), time.thread_time(), time.perf_counter()
    try:
        app(["simulate", "-o", out, "--duration", duration], standalone_mode=False)
    finally:
        sys.stdout.close()
        sys.stdout = stdout
        if os.path.exists(out):
            os.unlink(out)
    run_cpu, main_cpu, run_wall = time.process_time() - c1, time.thread_time() - m1, time.perf_counter() - t1
    main_phases = sum(v[1] for k, v in acc.items() if not any(w in k for w in MAIN_THREAD_LABELS))
    return {"interpreter_start_cpu": _START_CPU, "imports_cpu": imports_cpu, "imports_wall": imports_wall,
            "run_cpu_all_threads": run_cpu, "run_main_thread_cpu": main_cpu, "run_wall": run_wall,
            "argument_parsing_and_rest_cpu": main_cpu - main_phases,
            "phases": {k: {"wall": v[0], "cpu": v[1], "calls": v[2]} for k, v in acc.items()},
            "load_average": os.getloadavg()[0]}


if __name__ == "__main__":
    print(json.dumps(measure(sys.argv[1] if len(sys.argv) > 1 else "60")))
    sys.stdout.flush()
    os._exit(0)  # as the command does: no interpreter teardown
