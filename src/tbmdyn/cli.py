"""The ``tbmdyn`` command line (docs/formats.md). Every command takes ``-c FILE`` and ``--set``.

Exit status: 0 success, 2 bad input (one line naming file, key and reason; usage errors too),
1 internal failure (one line), 130/143 interrupted by SIGINT/SIGTERM (one line, old outputs intact).
User text (names, paths, values) is printed literally: the consoles interpret no markup.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

from tbmdyn.cli_output import (
    ProgressBar,
    cli_message,
    dumps,
    make_console,
    print_modal,
    print_summary,
    print_sweep,
)
from tbmdyn.errors import InputError, check_seed

_STATE = {"main": False}
"""``main``: running as the ``tbmdyn`` program (an interrupt then ends the process at once)."""


class _OneLineGroup(TyperGroup):
    """Usage errors (unknown option, bad value, missing option) as one line and exit 2."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        from tbmdyn.files import clear_interrupt

        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except Exception as exc:  # typer's (vendored) click exceptions: known by their interface
            name = type(exc).__name__
            if name == "NoArgsIsHelpError":
                sys.stdout.write(exc.ctx.get_help() + "\n")
                rv = 2
            elif name == "Abort":
                sys.stderr.write("tbmdyn: error: interrupted\n")
                rv = 130
            elif hasattr(exc, "format_message") and hasattr(exc, "exit_code"):
                ctx = getattr(exc, "ctx", None)
                where = f" (see {ctx.command_path} --help)" if ctx is not None else ""
                sys.stderr.write(f"tbmdyn: error: {' '.join(exc.format_message().split())}{where}\n")
                rv = exc.exit_code
            else:
                raise
        signum = clear_interrupt()
        if rv == 130 and signum:  # interrupted while parsing: typer says 130 for any signal
            rv = 128 + signum
        if not standalone_mode:
            return rv
        sys.exit(rv if isinstance(rv, int) else 0)


app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, cls=_OneLineGroup,
                  help="Coupled vibration of a hard-rock TBM host system.")


def _version(value: bool) -> None:
    if value:
        from tbmdyn import __version__

        sys.stdout.write(f"tbmdyn {__version__}\n")
        raise typer.Exit(0)


@app.callback()
def _root(version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                                help="print the version and exit")] = False) -> None:
    """Coupled vibration of a hard-rock TBM host system."""

ConfigOpt = Annotated[Path | None, typer.Option("--config", "-c", help="machine TOML file "
                                                "(default: the built-in machine)")]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="override PATH=VALUE, repeatable")]
JsonOpt = Annotated[bool, typer.Option("--json", help="machine-readable JSON on stdout")]


def _fail(message: str, code: int) -> None:
    sys.stderr.write(f"tbmdyn: error: {message}\n")
    raise typer.Exit(code)


def guarded(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn InputError into exit 2 with one line, any other failure into exit 1."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except typer.Exit:
            raise
        except InputError as exc:
            _fail(cli_message(exc), 2)
        except KeyboardInterrupt as exc:
            from tbmdyn.files import clear_interrupt

            clear_interrupt()
            code = getattr(exc, "exit_code", 130)
            sys.stderr.write("tbmdyn: error: interrupted\n")
            if _STATE["main"]:  # the outputs are settled (old ones intact): end now, wait for no thread
                with contextlib.suppress(Exception):
                    sys.stdout.flush()
                    sys.stderr.flush()
                os._exit(code)
            raise typer.Exit(code) from None
        except Exception as exc:
            from tbmdyn.files import disk_full

            if disk_full(exc):
                _fail("disk full: no space left on the output's file system (free some space or write "
                      "elsewhere); earlier outputs are unchanged", 2)
            if os.environ.get("TBMDYN_DEBUG"):
                raise
            _fail(f"internal error: {exc.__class__.__name__}: {exc} (set TBMDYN_DEBUG=1 for a "
                  "traceback)", 1)

    return wrapper


def _machine(config: Path | None, overrides: list[str] | None):
    from tbmdyn.machine.loader import load_machine

    return load_machine(config, overrides or ())


@app.command()
@guarded
def init(output: Annotated[Path, typer.Option("--output", "-o", help="file to write")],
         force: Annotated[bool, typer.Option(help="overwrite an existing file")] = False,
         config: ConfigOpt = None, set_: SetOpt = None) -> None:
    """Write the machine (default: the built-in one) as an editable, commented TOML file."""
    from tbmdyn.files import check_output_file, write_text_atomic
    from tbmdyn.machine.describe import commented_toml

    check_output_file(output)
    if output.exists() and not force:
        raise InputError("file exists (use --force to overwrite)", source=str(output), key="--output")
    write_text_atomic(output, commented_toml(_machine(config, set_)))
    make_console(stderr=True).print(f"wrote {output}")


@app.command()
@guarded
def params(config: ConfigOpt = None, set_: SetOpt = None, as_json: JsonOpt = False) -> None:
    """List the resolved parameters: value, unit and provenance."""
    from tbmdyn.machine.describe import parameter_rows, parameters_json

    machine = _machine(config, set_)
    if as_json:
        sys.stdout.write(parameters_json(machine) + "\n")
        return
    from rich.table import Table
    from rich.text import Text

    table = Table(title=f"Parameters of {machine.name}  (bold: assumptions, not from the paper)")
    for col in ("parameter", "value", "unit", "provenance"):
        table.add_column(col, overflow="fold")
    for row in parameter_rows(machine):
        value = f"{row.value:.6g}" if isinstance(row.value, float) else str(row.value)
        table.add_row(row.path, value, row.unit, Text(row.provenance, style="bold" if row.flagged else ""))
    make_console().print(table)


@app.command()
@guarded
def modal(config: ConfigOpt = None, set_: SetOpt = None, as_json: JsonOpt = False,
          n: Annotated[int | None, typer.Option("-n", help="modes to show (default 20; all in "
                                                "--json)")] = None) -> None:
    """Natural frequencies, mode classes, mesh/rotation frequencies and speeds to avoid."""
    from tbmdyn import api

    if n is not None and n < 0:
        raise InputError(f"must be >= 0, got {n}", key="-n")
    report = api.modal(_machine(config, set_))
    if as_json:
        sys.stdout.write(dumps(report.to_json_dict(n)) + "\n")
        return
    print_modal(report, 20 if n is None else n)


@app.command()
@guarded
def matrices(output: Annotated[Path, typer.Option("--output", "-o", help=".npz or .mat file")],
             config: ConfigOpt = None, set_: SetOpt = None,
             speed_loop: Annotated[bool, typer.Option(help="add the motors' speed loop (the time-domain "
                                                      "matrices of simulate)")] = False) -> None:
    """Write M, C, K (SI) and the DOF labels to .npz or MATLAB .mat (by suffix)."""
    import numpy as np

    from tbmdyn import api
    from tbmdyn.files import atomic_path

    suffix = output.suffix.lower()
    if suffix not in (".npz", ".mat"):
        raise InputError("unknown format: use a .npz or .mat file name", source=str(output),
                         key="--output")
    tbm = api.build(_machine(config, set_))
    mats = tbm.matrices
    C, K = mats.C, mats.K
    if speed_loop:
        from tbmdyn.analysis.response import speed_loop_matrices

        C, K = speed_loop_matrices(tbm)
    data = {"M": mats.M, "C": C, "K": K, "dofs": np.array(mats.dofs), "mesh_vectors": tbm.mesh_vectors}
    with atomic_path(output) as tmp:
        if suffix == ".npz":
            with open(tmp, "wb") as fh:
                np.savez(fh, **data)
        else:
            import scipy.io

            scipy.io.savemat(tmp, {**data, "dofs": np.array(mats.dofs, dtype=object)})
    make_console(stderr=True).print(f"wrote {output} ({len(mats.dofs)} DOFs)")


@app.command()
@guarded
def calibrate(param: Annotated[list[str], typer.Option("--param", help="PATH=LO:HI (SI), a parameter to fit "
                                                      "within bounds; repeatable")],
              target: Annotated[list[str], typer.Option("--target", help="F (Hz), F@MODE or F:gears|other; "
                                                        "repeatable")],
              config: ConfigOpt = None, set_: SetOpt = None, as_json: JsonOpt = False) -> None:
    """Fit machine parameters within bounds to target natural frequencies (modes followed by MAC)."""
    from tbmdyn.analysis.calibrate import Bound, Target
    from tbmdyn.analysis.calibrate import calibrate as fit

    res = fit(_machine(config, set_), [Bound.parse(p) for p in param], [Target.parse(t) for t in target])
    if as_json:
        sys.stdout.write(json.dumps(res.to_json_dict(), indent=1) + "\n")
        return
    from rich.table import Table

    console = make_console()
    table = Table(title="Fitted parameters (SI)")
    for col in ("parameter", "start", "fitted"):
        table.add_column(col, justify="left" if col == "parameter" else "right")
    for p, a, b in zip(res.parameters, res.start, res.values, strict=True):
        table.add_row(p, f"{a:.6g}", f"{b:.6g}")
    console.print(table)
    table = Table(title="Targets")
    for col in ("mode", "target Hz", "fitted Hz", "residual"):
        table.add_column(col, justify="right")
    for m, t, f, r in zip(res.modes, res.targets_hz, res.fitted_hz, res.residuals, strict=True):
        table.add_row(str(m + 1), f"{t:.4g}", f"{f:.4g}", f"{r:+.2e}")
    console.print(table)
    console.print("singular values of d ln f / d ln p: " + ", ".join(f"{s:.3g}" for s in res.singular_values)
                  + ("" if res.success else f"  (not converged: {res.message})"))


@app.command()
@guarded
def static(config: ConfigOpt = None, set_: SetOpt = None, as_json: JsonOpt = False) -> None:
    """Static deflection under the mean cutterhead loads (motors balance the load torque)."""
    from tbmdyn import api

    result = api.static(_machine(config, set_))
    if as_json:
        doc = {"dofs": list(result.dofs), "displacement": [float(v) for v in result.displacement],
               "motor_torque_nm": result.motor_torque, "residual": result.residual}
        sys.stdout.write(dumps(doc) + "\n")
        return
    from rich.table import Table

    table = Table(title="Static deflection under the mean loads (mm, mrad)")
    table.add_column("dof")
    table.add_column("value", justify="right")
    for label, value in zip(result.dofs, result.displacement, strict=True):
        table.add_row(label, f"{value * 1e3:.4f}")
    console = make_console()
    console.print(table)
    console.print(f"motor torque per motor {result.motor_torque / 1e3:.1f} kN*m")


@app.command()
@guarded
def simulate(output: Annotated[Path, typer.Option("--output", "-o", help="NetCDF file (.nc) to write")],
             config: ConfigOpt = None, set_: SetOpt = None,
             duration: Annotated[float | None, typer.Option(help="machine time, s")] = None,
             dt: Annotated[float | None, typer.Option(help="time step, s")] = None,
             seed: Annotated[int | None, typer.Option(help="random seed of the load fluctuation")] = None,
             output_every: Annotated[int | None, typer.Option(help="keep every N-th step")] = None,
             output_rate: Annotated[float | None, typer.Option(help="output samples per second "
                                                               "(instead of --output-every)")] = None,
             transient: Annotated[float | None, typer.Option(help="seconds skipped by the summary")] = None,
             save_forces: Annotated[bool, typer.Option(help="also store the generalized force")] = False,
             force_dt: Annotated[bool, typer.Option(help="accept a dt coarser than the mesh limit")] = False,
             summary_json: Annotated[Path | None, typer.Option(help="write the summary as JSON")] = None) -> None:
    """Newmark time response through the machine's loads; prints a per-body summary."""
    from tbmdyn import api
    from tbmdyn.files import check_free_space, check_output_file, same_file

    machine = _machine(config, set_)
    check_seed(seed)
    dt_used = machine.solver.dt if dt is None else dt
    if output_rate is not None:
        if not output_rate > 0:
            raise InputError("must be > 0", key="output_rate")
        if not dt_used > 0:
            raise InputError(f"dt must be > 0, got {dt_used:g}", key="solver.dt")
        output_every = max(1, round(1.0 / (output_rate * dt_used)))
    if output.suffix.lower() not in (".nc", ".nc4", ".netcdf"):
        raise InputError("expected a NetCDF file name ending in .nc", source=str(output), key="output")
    check_output_file(output)
    if summary_json is not None:
        check_output_file(summary_json, key="summary_json")
        if same_file(summary_json, output):
            raise InputError("is the same file as --output: give the summary its own file name",
                             source=str(summary_json), key="summary_json")
    tbm = api.build(machine)
    n_out = api.check_simulation(tbm, duration=duration, dt=dt, output_every=output_every, transient=transient,
                                 save_forces=save_forces)
    check_free_space(output, n_out * (len(tbm.dofs) * (3 if save_forces else 2) + 7) * 8)
    with ProgressBar("integrating") as advance:
        result = api.simulate(tbm, duration=duration, dt=dt, seed=seed, output_every=output_every,
                              save_forces=save_forces, force_dt=force_dt, on_progress=advance)
    result.to_netcdf(output)
    table = result.body_summary(transient)
    if summary_json is not None:
        from tbmdyn.files import write_text_atomic

        doc = {"seed": result.attrs["seed"], "transient_s": transient if transient is not None
               else result.default_transient(), "units": "mm or mrad",
               "rows": [{"body": b, "component": c, **{k: (v if isinstance(v, str) else float(v))
                                                       for k, v in row.items()}}
                        for (b, c), row in table.iterrows()]}
        write_text_atomic(summary_json, dumps(doc) + "\n", key="summary_json")
    print_summary(table, result, output)


# --- parameter studies: sweep, study, optimize (tbmdyn.studies.sweep / studies / optimize) ---

JobsOpt = Annotated[int | None, typer.Option("--jobs", "-j", help="local worker processes (default: all "
                                             "cores; 1: in this process)")]
WorkersOpt = Annotated[int | None, typer.Option("--workers", help="start a local Dask cluster of N workers")]
SchedulerOpt = Annotated[str | None, typer.Option("--scheduler", help="use the Dask cluster at this address "
                                                  "(or scheduler JSON file); a cluster you trust only: its "
                                                  "results are unpickled")]
TransientOpt = Annotated[float | None, typer.Option("--transient", help="machine time skipped before the "
                                                    "steady window, s (default 1)")]
DurationOpt = Annotated[float | None, typer.Option("--duration", help="machine time per case, s")]
DtOpt = Annotated[float | None, typer.Option("--dt", help="time step, s")]
SeedOpt = Annotated[int | None, typer.Option("--seed", help="base seed of the load fluctuation")]


@app.command()
@guarded
def sweep(output: Annotated[Path, typer.Option("--output", "-o", help="store, a NetCDF file (.nc)")],
          vary: Annotated[list[str] | None, typer.Option("--vary", help="PATH=V1,V2,... or PATH=START:STOP:N; "
                                                         "repeatable (Cartesian grid)")] = None,
          cases: Annotated[Path | None, typer.Option("--cases", help="CSV of cases: one column per "
                                                     "parameter path")] = None,
          metric: Annotated[list[str] | None, typer.Option("--metric", help="rms:LABEL, p2p:LABEL, max:LABEL, "
                                                           "radial-rms:BODY, freq:K, summary:DOF:COLUMN; "
                                                           "repeatable")] = None,
          transient: TransientOpt = None, duration: DurationOpt = None, dt: DtOpt = None, seed: SeedOpt = None,
          seed_mode: Annotated[str, typer.Option("--seed-mode", help="case: a seed per case from the base "
                                                 "seed and its parameters; common: the base seed")] = "case",
          jobs: JobsOpt = None, workers: WorkersOpt = None, scheduler: SchedulerOpt = None,
          overwrite: Annotated[bool, typer.Option(help="discard an existing store")] = False,
          config: ConfigOpt = None, set_: SetOpt = None) -> None:
    """Sweep parameters over a grid or a list of cases; rerun the same command to resume."""
    from tbmdyn.studies import Execution, RunSettings, build_cases, run_sweep
    from tbmdyn.studies.metrics import parse_metrics

    machine = _machine(config, set_)
    run = RunSettings(duration=duration, dt=dt, transient=transient, seed=seed)
    execution = Execution(jobs=jobs, workers=workers, scheduler=scheduler, progress=True)
    metrics = parse_metrics(metric)
    case_list = build_cases(machine, vary or [], cases)
    result = run_sweep(machine, case_list, metrics, output, run=run, execution=execution, seed_mode=seed_mode,
                       overwrite=overwrite)
    print_sweep(result)
    statuses = result.frame()["status"]
    if result.computed and not (statuses == "done").any():
        first = result.frame()["error"][statuses == "failed"]
        reason = first.iloc[0] if len(first) else "no case finished"
        all_input = result.input_failed == result.failed == result.computed
        _fail(f"every case failed, e.g. {reason}", 2 if all_input else 1)


@app.command()
@guarded
def study(name: Annotated[str, typer.Argument(help="mass-ratio, speed, layout, motor-shaft or all")],
          output: Annotated[Path, typer.Option("--output", "-o", help="directory for data, figures, "
                                               "findings")],
          duration: DurationOpt = None, transient: TransientOpt = None, dt: DtOpt = None, seed: SeedOpt = None,
          replicates: Annotated[int, typer.Option(help="load seeds per case (their spread is the error "
                                                  "bar)")] = 3,
          quick: Annotated[bool, typer.Option(help="fewer parameter values")] = False,
          jobs: JobsOpt = None, workers: WorkersOpt = None, scheduler: SchedulerOpt = None,
          overwrite: Annotated[bool, typer.Option(help="discard existing study stores")] = False,
          config: ConfigOpt = None, set_: SetOpt = None) -> None:
    """The paper's parameter studies (docs/model.md §11), each beside the paper's finding."""
    from rich.table import Table

    from tbmdyn.studies import Execution, RunSettings, run_studies

    machine = _machine(config, set_)
    run = RunSettings(duration=duration, dt=dt, transient=transient, seed=seed)
    execution = Execution(jobs=jobs, workers=workers, scheduler=scheduler, progress=True)
    results = run_studies(name, machine, output, run=run, execution=execution, replicates=replicates, quick=quick,
                          overwrite=overwrite)
    console = make_console()
    for res in results:
        table = Table(title=f"{res.title} (paper {res.figure_ref}): {res.settings['description']}")
        for col in ("quantity", "ours", "paper", "verdict"):
            table.add_column(col, overflow="fold")
        for row in res.findings.itertuples(index=False):
            table.add_row(row.quantity, row.ours, row.paper, row.verdict)
        console.print(table)
        console.print("wrote " + ", ".join(str(p) for p in res.files.values()))


@app.command()
@guarded
def optimize(parameter: Annotated[str, typer.Option("--parameter", help="machine path, or mass-fraction (the "
                                                    "center block's share of a 64 000 kg cutterhead)")],
             bounds: Annotated[str, typer.Option("--bounds", help="LO:HI")],
             metric: Annotated[str, typer.Option("--metric", help="what to minimize (sweep --metric grammar)")],
             maximize: Annotated[bool, typer.Option(help="maximize instead")] = False,
             xatol: Annotated[float | None, typer.Option(help="tolerance on the parameter (default 1e-3 of "
                                                         "the interval)")] = None,
             maxiter: Annotated[int, typer.Option(help="most evaluations per fit")] = 40,
             repeats: Annotated[int, typer.Option(help="re-evaluate the optimum with this many other "
                                                  "seeds")] = 5,
             refits: Annotated[int, typer.Option(help="repeat the whole fit with this many other "
                                                 "seeds")] = 3,
             transient: TransientOpt = None, duration: DurationOpt = None, dt: DtOpt = None, seed: SeedOpt = None,
             jobs: JobsOpt = None, as_json: JsonOpt = False, config: ConfigOpt = None,
             set_: SetOpt = None) -> None:
    """Design optimum of one parameter (bounded Brent search) with its spread over load seeds."""
    from tbmdyn.studies import Execution, RunSettings
    from tbmdyn.studies import optimize as run_optimize

    machine = _machine(config, set_)
    result = run_optimize(machine, parameter, bounds, metric, run=RunSettings(duration=duration, dt=dt,
                          transient=transient, seed=seed), execution=Execution(jobs=jobs), maximize=maximize,
                          xatol=xatol, maxiter=maxiter, repeats=repeats, refits=refits)
    if as_json:
        sys.stdout.write(dumps(result.to_dict()) + "\n")
        return
    console = make_console()
    for line in result.lines():
        console.print(line)


@app.command()
@guarded
def report(output: Annotated[Path, typer.Option("--output", "-o", help="report folder: new, empty "
                                                "or an earlier report (replaced when complete)")],
           config: ConfigOpt = None, set_: SetOpt = None,
           studies: Annotated[bool, typer.Option("--studies", help="also run the paper's four "
                                                 "parameter studies (slow)")] = False,
           export: Annotated[list[str] | None, typer.Option("--export", help="also write DIR/"
                                                            "tbmdyn.mat: 'mat' (repeatable)")] = None,
           duration: Annotated[float | None, typer.Option("--duration", help="simulated time of "
                                                          "the time response, s (default: "
                                                          "solver.duration)")] = None) -> None:
    """Everything for one machine as a self-contained HTML report: DIR/index.html, figures, data."""
    from tbmdyn.report import stage_count, terminal_progress, write_report

    machine = _machine(config, set_)
    with terminal_progress(stage_count(studies, export or ())) as stage:
        result = write_report(machine, output, studies=studies, export=export or (),
                              duration=duration, source=str(config) if config else None,
                              overrides=set_ or (), progress=stage)
    for warning in result.warnings:
        sys.stderr.write(f"tbmdyn: warning: {warning}\n")
    make_console(stderr=True).print(f"wrote {result.index} ({result.size_bytes / 1e6:.1f} MB, "
                                f"{result.seconds:.0f} s)")


def main() -> None:
    """Entry point of the ``tbmdyn`` script: SIGINT/SIGTERM end a command with 130/143, one line."""
    from tbmdyn.files import command_line_process
    from tbmdyn.runtime import single_thread_blas_env

    single_thread_blas_env()  # before numpy loads: reproducible numbers (tbmdyn.runtime)

    _STATE["main"] = True
    command_line_process(debug=bool(os.environ.get("TBMDYN_DEBUG")))
    app()


if __name__ == "__main__":
    main()
