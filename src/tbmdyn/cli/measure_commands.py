"""Commands about measured vibration: compare (identify a record, put it beside the model)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from tbmdyn.cli.frame import ConfigOpt, JsonOpt, SetOpt, app, guarded, machine_from_options
from tbmdyn.cli_output import dumps, make_console
from tbmdyn.errors import InputError

MeasuredOpt = Annotated[Path, typer.Option("--measured", help="measured record: CSV, or UFF (.uff/.unv)")]
SensorsOpt = Annotated[Path, typer.Option("--sensors", help="sensor file (TOML): channel, quantity, unit, place")]
BandOpt = Annotated[str, typer.Option("--band", help="frequency band LOW:HIGH, Hz")]


def parse_band(text: str) -> tuple[float, float]:
    """``LOW:HIGH`` in Hz."""
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise InputError(f"expected LOW:HIGH in Hz, got {text!r}", key="band") from None
    return lo, hi


def parse_windows(text: str | None) -> tuple[tuple[float, float], ...]:
    """``LOW:HIGH[,LOW:HIGH...]`` in Hz (None or empty: none)."""
    if not text:
        return ()
    out = []
    for part in text.split(","):
        try:
            lo, hi = (float(v) for v in part.split(":"))
        except ValueError:
            raise InputError(f"expected LOW:HIGH[,LOW:HIGH...] in Hz, got {text!r}", key="--close-modes") from None
        out.append((lo, hi))
    return tuple(out)


def check_noise(noise: float | None) -> float | None:
    """The sensor noise fraction of ``--noise`` (None: the shape-amplitude rule)."""
    if noise is not None and not (0 <= noise < 1):
        raise InputError(f"must be a fraction of each channel's RMS in [0, 1), got {noise:g}", key="--noise")
    return noise


def measured_comparison(config, set_, measured: Path, sensors: Path, band: str, simulate_seconds: float = 0.0, *,
                        refine_close: bool = False, close_modes: str | None = None, noise: float | None = None):
    """Machine, record and :class:`~tbmdyn.analysis.measured.MeasuredComparison` of the options."""
    from tbmdyn import api
    from tbmdyn.analysis.measured import compare_measurement
    from tbmdyn.analysis.oma import OMASettings
    from tbmdyn.measurement import load_sensors, read_record

    windows = parse_windows(close_modes)
    noise = check_noise(noise)
    band_hz = parse_band(band)
    OMASettings(band_hz=band_hz, close_modes=windows).check()  # a window outside the band: one line, first
    machine = machine_from_options(config, set_)
    sensor_set = load_sensors(sensors)
    record = read_record(measured, sensor_set)
    tbm = api.build(machine)
    settings = OMASettings(refine_close=refine_close, close_modes=windows)
    return machine, compare_measurement(tbm, record, band_hz=band_hz, settings=settings,
                                        simulate_seconds=simulate_seconds, noise=noise)


@app.command()
@guarded
def compare(measured: MeasuredOpt, sensors: SensorsOpt,
            output: Annotated[Path | None, typer.Option("--output", "-o", help="folder of the report section "
                                                        "(index.html, figures/, data/)")] = None,
            band: BandOpt = "2:100",
            simulate: Annotated[float, typer.Option(help="seconds of simulation sampled like the sensors for "
                                                    "the spectra overlay (0: none)")] = 20.0,
            noise: Annotated[float, typer.Option("--noise", help="sensor noise as a fraction of each channel's "
                                                 "RMS, for the Cramér-Rao rule of 'not observable'")] = 0.05,
            refine_close: Annotated[bool, typer.Option("--refine-close", help="refine SSI's clusters of "
                                                       "overlapping modes by the local spectral fit")] = False,
            close_modes: Annotated[str | None, typer.Option("--close-modes", help="windows LOW:HIGH[,LOW:HIGH] Hz "
                                                            "whose modes come from the maximum-likelihood "
                                                            "spectral fit instead of SSI")] = None,
            config: ConfigOpt = None, set_: SetOpt = None, as_json: JsonOpt = False) -> None:
    """Identify the modes of a measured record (SSI-cov) and pair them with the model's by MAC."""
    if not (simulate >= 0):
        raise InputError(f"must be >= 0 s, got {simulate:g}", key="--simulate")
    if output is not None:
        from tbmdyn.report.staging import check_target

        check_target(output)
    machine, mc = measured_comparison(config, set_, measured, sensors, band, simulate, refine_close=refine_close,
                                      close_modes=close_modes, noise=noise)
    table = mc.comparison.to_pandas()
    if output is not None:
        from tbmdyn.report.build import write_compare_report

        write_compare_report(mc, output, source=str(config) if config else "<built-in machine>")
    if as_json:
        doc = {"record": str(measured), "sample_rate_hz": mc.record.sample_rate, "findings": mc.record.findings,
               "identified": mc.identification.to_pandas().to_dict(orient="records"),
               "pairs": table.to_dict(orient="records"),
               "mac": mc.comparison.mac.tolist(),
               "observability": None if mc.observability is None
               else mc.observability.to_pandas().to_dict(orient="records")}
        sys.stdout.write(dumps(doc) + "\n")
    else:
        from rich.table import Table

        from tbmdyn.analysis.observability import status_with_reason

        console = make_console()
        for f in mc.record.findings:
            console.print(f"note: {f}")
        t = Table(title=f"{machine.name}: model modes against {measured}")
        for col in ("model mode", "model Hz", "identified Hz", "difference", "MAC", "status"):
            t.add_column(col, justify="right")
        for r in table.itertuples():
            found = r.identified_hz == r.identified_hz
            t.add_row(r.model_mode, f"{r.model_hz:.3f}", f"{r.identified_hz:.3f}" if found else "-",
                      f"{r.difference:+.2%}" if found else "-", f"{r.mac:.3f}" if found else "-",
                      status_with_reason(r.status, r.model_hz, mc.observability))
        console.print(t)
        harm = ", ".join(f"{h.frequency_hz:.2f} Hz ({h.harmonic})" for h in mc.identification.harmonics)
        console.print(f"harmonics, not modes: {harm or 'none'}")
    if output is not None:
        make_console(stderr=True).print(f"wrote {output / 'index.html'}")
