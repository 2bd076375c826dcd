"""The report command."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from tbmdyn.cli.frame import ConfigOpt, SetOpt, app, guarded, machine_from_options
from tbmdyn.cli_output import (
    make_console,
)
from tbmdyn.errors import InputError


@app.command()
@guarded
def report(output: Annotated[Path, typer.Option("--output", "-o", help="report folder: new, empty "
                                                "or an earlier report (replaced when complete); "
                                                "with --single-file a FILE.html")],
           config: ConfigOpt = None, set_: SetOpt = None,
           studies: Annotated[bool, typer.Option("--studies", help="also run the paper's four "
                                                 "parameter studies (slow)")] = False,
           studies_quick: Annotated[bool, typer.Option("--studies-quick", help="also run the four "
                                                       "studies quickly: fewer values, one load seed, "
                                                       "--duration s per case (a preview)")] = False,
           export: Annotated[list[str] | None, typer.Option("--export", help="also write DIR/"
                                                            "tbmdyn.mat: 'mat' (repeatable)")] = None,
           duration: Annotated[float | None, typer.Option("--duration", help="simulated time of "
                                                          "the time response, s (default: "
                                                          "solver.duration)")] = None,
           single_file: Annotated[bool, typer.Option("--single-file", help="write one HTML file "
                                                     "(-o FILE.html) carrying every figure, table and "
                                                     "data file, to mail or archive")] = False,
           measured: Annotated[Path | None, typer.Option("--measured", help="measured record (CSV, UFF, "
                                                         "TDMS): adds the section 'Measured against the "
                                                         "model' (needs --sensors)")] = None,
           sensors: Annotated[Path | None, typer.Option("--sensors", help="sensor file (TOML) of the "
                                                        "--measured record")] = None,
           band: Annotated[str, typer.Option("--band", help="band of the identification LOW:HIGH, "
                                             "Hz")] = "2:100",
           event: Annotated[list[str] | None, typer.Option("--event", help="NAME:PARAM=VALUE,... adds the "
                                                           "section 'Events', one nonlinear run per event "
                                                           "(repeatable)")] = None,
           png: Annotated[bool, typer.Option("--png", help="also write every figure as PNG (150 dpi) "
                                             "beside its SVG")] = False) -> None:
    """Everything for one machine as a self-contained HTML report: DIR/index.html, figures, data."""
    from tbmdyn.cli.measure_commands import parse_band

    if (measured is None) != (sensors is None):  # before the report's imports: bad input fails fast
        raise InputError("a measured record needs its sensor file and the other way round",
                         key="sensors" if sensors is None else "measured")
    measured_band = parse_band(band)
    from tbmdyn.report import stage_count, terminal_progress, write_report

    machine = machine_from_options(config, set_)
    with terminal_progress(stage_count(studies or studies_quick, export or (), measured is not None,
                                       bool(event))) as stage:
        result = write_report(machine, output, studies=studies, export=export or (),
                              duration=duration, source=str(config) if config else None,
                              overrides=set_ or (), progress=stage, single_file=single_file,
                              measured=measured, sensors=sensors, measured_band=measured_band,
                              events=event or (), studies_quick=studies_quick, png=png)
    for warning in result.warnings:
        sys.stderr.write(f"tbmdyn: warning: {warning}\n")
    make_console(stderr=True).print(f"wrote {result.index} ({result.size_bytes / 1e6:.1f} MB, "
                                f"{result.seconds:.0f} s)")


