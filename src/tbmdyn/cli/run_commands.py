"""Commands that run the machine in time: simulate, sweep, study, optimize."""

from __future__ import annotations

import sys
import threading
from pathlib import Path
from typing import Annotated

import typer

from tbmdyn.cli.drive_commands import ModelOpt, TorqueOpt, simulate_model
from tbmdyn.cli.frame import ConfigOpt, JsonOpt, SetOpt, app, fail, guarded, machine_from_options
from tbmdyn.cli_output import (
    ProgressBar,
    dumps,
    make_console,
    print_link_summary,
    print_replicates,
    print_seed_summary,
    print_summary,
    print_sweep,
)
from tbmdyn.errors import InputError, check_seed
from tbmdyn.files import join_or_interrupt


@app.command()
@guarded
def simulate(output: Annotated[Path, typer.Option("--output", "-o", help="NetCDF file (.nc) to write")],
             config: ConfigOpt = None, set_: SetOpt = None,
             duration: Annotated[float | None, typer.Option(help="machine time, s")] = None,
             dt: Annotated[float | None, typer.Option(help="time step, s")] = None,
             seed: Annotated[int | None, typer.Option(help="random seed of the load fluctuation")] = None,
             seeds: Annotated[int | None, typer.Option("--seeds", help="N load realisations, seeds SEED .. "
                                                       "SEED + N - 1, integrated together")] = None,
             seed_list: Annotated[str | None, typer.Option("--seed-list", help="load realisations of these "
                                                           "seeds (comma-separated)")] = None,
             output_every: Annotated[int | None, typer.Option(help="keep every N-th step")] = None,
             output_rate: Annotated[float | None, typer.Option(help="output samples per second "
                                                               "(instead of --output-every)")] = None,
             transient: Annotated[float | None, typer.Option(help="seconds skipped by the summary")] = None,
             save_forces: Annotated[bool, typer.Option(help="also store the generalized force")] = False,
             save_links: Annotated[list[str] | None, typer.Option(
                 "--save-links", help="store the internal loads matching PATTERN (mesh*, shaft5, bearing.*; "
                 "'*': all), repeatable or comma-separated")] = None,
             save_accelerations: Annotated[bool, typer.Option(help="also store the accelerations")] = False,
             force_dt: Annotated[bool, typer.Option(help="accept a dt coarser than the mesh limit")] = False,
             scheme: Annotated[str | None, typer.Option(
                 help="time integration: newmark, or exponential (exact between the mesh switch instants; "
                 "sets solver.scheme)")] = None,
             summary_json: Annotated[Path | None, typer.Option(help="write the summary as JSON")] = None,
             model: ModelOpt = None, torque: TorqueOpt = None,
             double: Annotated[bool, typer.Option("--double", help="store the time series as 64-bit floats "
                                                  "(default 32-bit: 7 digits, a third of the size)")] = False,
             legacy_variables: Annotated[bool, typer.Option("--legacy-variables", help="also write the "
                                                            "deprecated mixed-unit variables (displacement, "
                                                            "velocity, static, loads, force)")] = False,
             event: Annotated[list[str] | None, typer.Option(
                 "--event", help="NAME:PARAM=VALUE,... (as `tbmdyn events`), repeatable: the nonlinear solver "
                 "with backlash through these events together")] = None) -> None:
    """Time response through the machine's loads (Newmark, or --scheme exponential); prints a per-body summary."""
    from tbmdyn import api
    from tbmdyn.files import check_free_space, check_output_file, same_file

    if (seeds is not None or seed_list is not None) and (model is not None or legacy_variables):
        raise InputError("load realisations are for the machine's own dataset (no model file, no legacy "
                         "variables)", key="--model" if model is not None else "--legacy-variables")
    if model is not None:  # any drive train from a model file, under torque inputs
        simulate_model(model, torque, duration, dt, output, machine_options=bool(config or set_))
        return
    if torque:
        raise InputError("torque inputs need a model file (-m)", key="--torque")
    if scheme is not None:
        set_ = [*(set_ or []), f"solver.scheme={scheme}"]
    if event:
        _refuse_with_events(seeds=seeds, seed_list=seed_list, model=model, torque=torque, scheme=scheme,
                            save_forces=save_forces, save_links=save_links, save_accelerations=save_accelerations,
                            legacy_variables=legacy_variables, transient=transient)
        if seed is not None:
            check_seed(seed)
            set_ = [*(set_ or []), f"loads.seed={seed}"]
    machine = machine_from_options(config, set_)
    check_seed(seed)
    realisations = _realisations(seeds, seed_list, seed, machine.loads.seed)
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
    if event:
        from tbmdyn.cli.event_commands import simulate_with_events

        simulate_with_events(event, machine, output, duration=duration, dt=dt, output_every=output_every,
                             force_dt=force_dt, summary_json=summary_json, double=double)
        return
    tbm = api.build(machine)
    n_out = api.check_simulation(tbm, duration=duration, dt=dt, output_every=output_every, transient=transient,
                                 save_forces=save_forces)
    check_free_space(output, n_out * (len(tbm.dofs) * (3 if save_forces else 2) + 7) * 8 * len(realisations or [0]))
    patterns = None if save_links is None else [p.strip() for item in save_links for p in item.split(",") if p.strip()]
    if patterns is not None:
        from tbmdyn.analysis.link_data import select_link_loads

        select_link_loads(tbm, patterns)  # an unknown link name fails before any work
    if realisations is not None:
        _simulate_seeds(api, tbm, realisations, output, summary_json, duration=duration, dt=dt,
                        output_every=output_every, transient=transient, save_forces=save_forces, force_dt=force_dt,
                        save_links=patterns, save_accelerations=save_accelerations, double=double)
        return
    importer = _import_in_background(*WRITER_MODULES)
    with ProgressBar("integrating") as advance:
        result = api.simulate(tbm, duration=duration, dt=dt, seed=seed, output_every=output_every,
                              save_forces=save_forces, force_dt=force_dt, on_progress=advance,
                              save_links=patterns, save_accelerations=save_accelerations)
    join_or_interrupt(importer)  # (a pending interrupt ends the wait: the thread may wait on a lock it left)
    result.to_netcdf(output, precision="double" if double else "single", legacy=legacy_variables)
    table = result.body_summary_table(transient, units="display")  # the printed table: mm, mrad
    if summary_json is not None:  # the file: SI, each row's unit named
        from tbmdyn.files import write_text_atomic

        si = result.body_summary_table(transient)
        doc = {"seed": result.attrs["seed"], "transient_s": transient if transient is not None
               else result.default_transient(), "units": "SI",
               "rows": [{"body": b, "component": c, **values, "unit": unit} for b, c, values, unit in si.rows()]}
        if result.links is not None:
            links = result.link_summary(transient)
            doc["links"] = [{"link": name, **{k: (v if isinstance(v, str) else float(v)) for k, v in row.items()}}
                            for name, row in links.iterrows()]
        write_text_atomic(summary_json, dumps(doc) + "\n", key="summary_json")
    print_summary(table, result, output)
    if result.links is not None:
        print_link_summary(result.link_summary(transient))


WRITER_MODULES = ("tbmdyn.machine.describe", "h5netcdf", "h5netcdf.legacyapi", "h5py._hl.dims", "isal.isal_zlib",
                  "tbmdyn.analysis.response_file", "rich.console", "rich.table")
"""What ``simulate`` imports only after the integration: the result's attributes, the NetCDF
writer (with the submodules h5netcdf and h5py load on first use) and the summary table. A name a
library version does not have is skipped (:func:`_import_in_background`)."""


def _import_in_background(*names: str) -> threading.Thread:
    """Import ``names`` in a thread while the caller sets up and integrates (numba's loading of
    the cached kernels and the kernel itself release the interpreter lock, and the second core
    has room beside the load and filter threads): about 0.1 s of start-up off the command's
    critical path. These libraries share no module with what
    the integration imports meanwhile (numba, scipy), so the two cannot wait on each other's
    import locks. A failing import is skipped quietly: the caller's own import then raises it
    where the module is used (``isal`` may be missing: the writer then deflates with zlib).
    Join the thread before using the modules."""
    import importlib

    def work() -> None:
        for name in names:
            try:
                importlib.import_module(name)
            except Exception:  # raised again, with its message, where the caller imports it
                continue

    thread = threading.Thread(target=work, name="tbmdyn-imports", daemon=True)  # an interrupt waits for nothing
    thread.start()
    return thread


def _refuse_with_events(**given: object) -> None:
    """``simulate --event`` runs the nonlinear solver: the linear run's other options do not apply."""
    for name, value in given.items():
        if value not in (None, False, []):
            raise InputError("does not apply to a run with --event (the nonlinear solver with backlash)",
                             key="--" + name.replace("_", "-"))


def _realisations(seeds: int | None, seed_list: str | None, seed: int | None, machine_seed: int) -> list[int] | None:
    """The seeds of ``--seeds N`` / ``--seed-list A,B,..`` (None: one run), checked."""
    if seeds is None and seed_list is None:
        return None
    from tbmdyn.analysis.ensemble import realisation_seeds  # (pandas: not for a single run)

    if seeds is not None and seed_list is not None:
        raise InputError("give either --seeds N or --seed-list, not both", key="seed_list")
    if seed_list is None:
        return realisation_seeds(seeds, seed, machine_seed)
    try:
        values = [int(v) for v in seed_list.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"expected comma-separated integers, got {seed_list!r}", key="seed_list") from None
    return realisation_seeds(values, seed, machine_seed)


def _simulate_seeds(api, tbm, seeds: list[int], output: Path, summary_json: Path | None, *, transient: float | None,
                    double: bool, **kw) -> None:
    """``simulate --seeds``: the realisations integrated together, one file with a ``realization``
    dimension, the summary over the realisations (mean and confidence interval)."""
    from tbmdyn.analysis.ensemble import CONFIDENCE

    with ProgressBar("integrating") as advance:
        ens = api.simulate(tbm, seeds=seeds, on_progress=advance, **kw)
    ens.to_netcdf(output, precision="double" if double else "single")
    table = ens.summary(transient, units="display")
    if summary_json is not None:
        from tbmdyn.files import write_text_atomic

        si = ens.summary(transient)
        doc = {"seeds": list(ens.seeds), "transient_s": transient if transient is not None
               else ens.default_transient(), "units": "SI", "confidence": CONFIDENCE,
               "rows": [{"body": b, "component": c, **{k: (v if isinstance(v, str) else float(v))
                                                       for k, v in row.items()}}
                        for (b, c), row in si.iterrows()]}
        write_text_atomic(summary_json, dumps(doc) + "\n", key="summary_json")
    print_seed_summary(table, ens, output, CONFIDENCE)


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
def sweep(output: Annotated[str, typer.Option("--output", "-o", help="store, a NetCDF file (.nc): a path or an "
                                                "fsspec URL (s3://bucket/s.nc)")],
          vary: Annotated[list[str] | None, typer.Option("--vary", help="PATH=V1,V2,... or PATH=START:STOP:N; "
                                                         "repeatable (Cartesian grid)")] = None,
          cases: Annotated[Path | None, typer.Option("--cases", help="CSV of cases: one column per "
                                                     "parameter path")] = None,
          metric: Annotated[list[str] | None, typer.Option("--metric", help="rms:LABEL, p2p:LABEL, max:LABEL, "
                                                           "rms:link:NAME, kv:mesh*, share:pinion*, life:PART, "
                                                           "radial-rms:BODY, freq:K, summary:DOF:COLUMN; "
                                                           "repeatable")] = None,
          transient: TransientOpt = None, duration: DurationOpt = None, dt: DtOpt = None, seed: SeedOpt = None,
          seed_mode: Annotated[str, typer.Option("--seed-mode", help="case: a seed per case from the base "
                                                 "seed and its parameters; common: the base seed")] = "case",
          replicates: Annotated[int, typer.Option("--replicates", help="load seeds per case (replicate k: base "
                                                  "seed + k), integrated together; the store holds each")] = 1,
          jobs: JobsOpt = None, workers: WorkersOpt = None, scheduler: SchedulerOpt = None,
          overwrite: Annotated[bool, typer.Option(help="discard an existing store")] = False,
          config: ConfigOpt = None, set_: SetOpt = None) -> None:
    """Sweep parameters over a grid or a list of cases; rerun the same command to resume."""
    from tbmdyn.studies import Execution, RunSettings, build_cases, run_sweep
    from tbmdyn.studies.metrics import parse_metrics

    machine = machine_from_options(config, set_)
    run = RunSettings(duration=duration, dt=dt, transient=transient, seed=seed)
    execution = Execution(jobs=jobs, workers=workers, scheduler=scheduler, progress=True)
    metrics = parse_metrics(metric)
    case_list = build_cases(machine, vary or [], cases)
    if replicates != 1:
        from tbmdyn.studies.replicates import replicate_cases

        check_seed(seed)
        case_list = replicate_cases(case_list, replicates, machine.loads.seed if seed is None else seed)
    result = run_sweep(machine, case_list, metrics, output, run=run, execution=execution, seed_mode=seed_mode,
                       overwrite=overwrite)
    print_sweep(result)
    if replicates > 1:
        from tbmdyn.analysis.ensemble import CONFIDENCE
        from tbmdyn.studies.replicates import replicate_spread

        print_replicates(replicate_spread(result.frame(), result.metrics), result.metrics, CONFIDENCE)
    statuses = result.frame()["status"]
    if result.computed and not (statuses == "done").any():
        first = result.frame()["error"][statuses == "failed"]
        reason = first.iloc[0] if len(first) else "no case finished"
        all_input = result.input_failed == result.failed == result.computed
        fail(f"every case failed, e.g. {reason}", 2 if all_input else 1)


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

    machine = machine_from_options(config, set_)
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

    machine = machine_from_options(config, set_)
    result = run_optimize(machine, parameter, bounds, metric, run=RunSettings(duration=duration, dt=dt,
                          transient=transient, seed=seed), execution=Execution(jobs=jobs), maximize=maximize,
                          xatol=xatol, maxiter=maxiter, repeats=repeats, refits=refits)
    if as_json:
        sys.stdout.write(dumps(result.to_dict()) + "\n")
        return
    console = make_console()
    for line in result.lines():
        console.print(line)


