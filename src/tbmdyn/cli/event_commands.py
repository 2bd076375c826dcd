"""The ``events`` command: the nonlinear time response with backlash through operating events."""

from __future__ import annotations

from typing import Annotated

import typer

from tbmdyn.cli.frame import ConfigOpt, JsonOpt, SetOpt, app, guarded, machine_from_options
from tbmdyn.cli_output import dumps, make_console
from tbmdyn.errors import InputError


@app.command()
@guarded
def events(config: ConfigOpt = None, set_: SetOpt = None,
           event: Annotated[list[str] | None, typer.Option(
               "--event", help="NAME:PARAM=VALUE,... (impact, jam, motor-trip, gripper-slip, start-up, "
                               "emergency-stop), repeatable; "
                               "default: the machine's operation.events, else steady boring")] = None,
           duration: Annotated[float, typer.Option(help="machine time, s")] = 0.5,
           dt: Annotated[float | None, typer.Option(help="time step, s (default solver.dt)")] = None,
           backlash: Annotated[float | None, typer.Option(help="backlash, m (default drive.backlash)")] = None,
           force_dt: Annotated[bool, typer.Option(help="accept a dt coarser than the mesh limit")] = False,
           json_: JsonOpt = False) -> None:
    """Nonlinear response (backlash, contact loss) to each event: mesh force peaks, dynamic
    factors, contact loss and impacts, peak bearing loads and shaft torques."""
    from tbmdyn import api
    from tbmdyn.analysis.nonlinear.events import parse_event
    from tbmdyn.analysis.nonlinear.scenario import simulate_event

    machine = machine_from_options(config, set_)
    specs = list(event or [])
    key = "event"
    if not specs:
        specs, key = list(machine.operation.events), "operation.events"
    parsed = [parse_event(s, key=key) for s in specs] or [None]
    tbm = api.build(machine)
    rows = [simulate_event(tbm, e, duration=duration, dt=dt, backlash=backlash, force_dt=force_dt).summary()
            for e in parsed]
    if json_:
        typer.echo(dumps(rows))
        return
    console = make_console()
    for r in rows:
        print_event_row(console, r)


def simulate_with_events(specs: list[str], machine, output, *, duration: float | None, dt: float | None,
                         output_every: int | None, force_dt: bool, summary_json, double: bool) -> None:
    """``simulate --event ...``: the nonlinear solver with backlash through the steady loads and
    every event together (parsed and checked as by ``events``); writes the usual dataset (the
    event summary in its attributes) and prints the summary (docs/formats.md §16)."""
    from tbmdyn import api
    from tbmdyn.analysis.nonlinear.events import parse_event
    from tbmdyn.analysis.nonlinear.scenario import simulate_event
    from tbmdyn.files import write_text_atomic

    parsed = [parse_event(s, key="event") for s in specs]
    tbm = api.build(machine)
    every = 1 if output_every is None else output_every
    if every < 1:
        raise InputError("must be >= 1", key="output_every")
    run = simulate_event(tbm, parsed, duration=machine.solver.duration if duration is None else duration,
                         dt=dt, output_every=every, force_dt=force_dt)
    run.to_response().to_netcdf(output, precision="double" if double else "single")
    row = run.summary()
    if summary_json is not None:
        write_text_atomic(summary_json, dumps({"units": "SI", **row}) + "\n", key="summary_json")
    print_event_row(make_console(), row)
    make_console().print(f"wrote {output}: {len(run.result.time)} samples of {len(tbm.dofs)} DOFs")


def print_event_row(console, r: dict) -> None:
    """One line per run: the closing-note figures of the summary."""
    lost = f"contact lost at {r['first_contact_loss_s']:.4f} s" if r["contact_lost"] else "contact kept"
    console.print(f"{r['event']}: peak mesh force {r['peak_mesh_force_n'] / 1e3:.1f} kN "
                  f"(dynamic factor {r['dynamic_factor']:.2f}), {lost}, {r['events']} flank changes; "
                  f"bearing radial {r['peak_bearing_radial_n'] / 1e3:.0f} kN, axial "
                  f"{r['peak_bearing_axial_n'] / 1e6:.2f} MN; "
                  f"shaft torque {r['peak_shaft_torque_nm'] / 1e3:.1f} kN*m")
