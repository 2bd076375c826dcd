"""The JSON documents of the command line as pydantic models, and their JSON Schemas.

One model per document (``params --json``, ``modal --json``, ``static --json``,
``calibrate --json``, ``optimize --json``, ``simulate --summary-json``, ``frf --json``,
``life --json``, ``events --json``, ``compare --json``, ``modal -m MODEL.toml --json``); :data:`DOCUMENTS` names
them. The schemas published in ``docs/schemas/`` are generated from these models by
``make schemas`` (``python -m tbmdyn.cli.schemas docs/schemas``), and the test suite checks that
they are current and that every command's output validates against its schema.

A number that is not finite is written as ``null`` (strict JSON), so computed numbers are typed
``number or null``. All values are SI unless a key's name says otherwise (``_hz``, ``_rpm``,
``_nm``); the simulate summary names each row's unit (m or rad).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, RootModel

__all__ = ["DOCUMENTS", "schema_of", "write_schemas"]

Number = float | None
"""A computed number; ``null`` when it is not finite."""


class _Doc(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ParamRow(_Doc):
    """One resolved machine parameter."""

    path: str = Field(description="dotted key, e.g. drive.mesh_stiffness or derived.mesh_frequency")
    value: float | int | str | bool | list[Any] | None = Field(description="resolved value, in unit")
    unit: str = Field(description="SI unit, the unit of the key's suffix, '-' for a ratio, '' for counts and names")
    provenance: str = Field(description="provenance tag, e.g. [T1], [derived: ...], [assumed]")
    description: str = Field(description="one line")
    derived: bool = Field(description="the value was computed, not given")
    flagged: bool = Field(description="an assumption the user should check")


class ParamsDocument(RootModel[list[ParamRow]]):
    """``tbmdyn params --json``: every resolved parameter, in machine-file order."""


class ModeRecord(_Doc):
    """One mode of ``tbmdyn modal --json``."""

    index: int = Field(ge=1, description="mode number, from 1")
    frequency_hz: Number = Field(description="natural frequency, Hz (rigid modes: 0)")
    rigid: bool
    class_: str = Field(alias="class", description="mode class, e.g. 'torsional: motors'")
    damping_ratio: Number = Field(description="damping ratio of the time-domain system (speed loops included)")
    damped_frequency_hz: Number = Field(default=None, description="damped frequency of the paired complex mode, Hz "
                                        "(absent when the model has no damped analysis, e.g. modal -m)")
    damped_natural_frequency_hz: Number = Field(default=None,
                                                description="|lambda| / 2 pi of the paired complex mode, Hz")
    log_decrement: Number = Field(default=None, description="logarithmic decrement of the paired complex mode")
    damping_mac: Number = Field(default=None, description="MAC of the paired complex mode with the real one")
    energy_by_class: dict[str, Number] = Field(description="torsional, lateral, axial, overturning -> fraction")
    energy_by_body: dict[str, Number] = Field(description="body -> fraction of the kinetic energy")
    energy_by_dof: dict[str, Number] = Field(description="DOF label -> fraction of the kinetic energy")


class CriticalSpeed(_Doc):
    """A speed at which an excitation order meets a natural frequency."""

    speed_rpm: Number
    order: str = Field(description="excitation order, e.g. 'gear mesh (174x)'")
    mode: int = Field(ge=1)
    frequency_hz: Number
    band_low_rpm: Number
    band_high_rpm: Number


class ModalDocument(_Doc):
    """``tbmdyn modal --json``: natural frequencies, modes, Table 4 and the speeds to avoid."""

    machine: str
    dofs: list[str] = Field(description="DOF labels, matrix order")
    frequencies_hz: list[Number] = Field(description="every natural frequency, Hz, ascending")
    rigid_modes: list[int] = Field(description="1-based indices of the rigid modes")
    modes: list[ModeRecord]
    speed_rpm: Number = Field(description="cutterhead speed, rpm")
    mesh_frequency_hz: Number
    rotation_frequency_hz: Number
    pinion_speed_rpm: Number
    pinion_rotation_frequency_hz: Number
    speed_range_rpm: list[Number] = Field(min_length=2, max_length=2, description="[lo, hi], rpm")
    resonance_margin: Number = Field(description="relative margin (0.05 = 5 %)")
    speeds_to_avoid_rpm: list[Number]
    critical_speeds: list[CriticalSpeed]
    operating_point_warnings: list[str]


class StaticDocument(_Doc):
    """``tbmdyn static --json``: the static deflection under the mean loads (SI)."""

    dofs: list[str]
    displacement: list[Number] = Field(description="per DOF, m (translations) or rad (rotations)")
    motor_torque_nm: Number = Field(description="balancing torque per motor, N m")
    residual: Number = Field(description="relative residual |Kx - f| / |f|")


class FittedParameter(_Doc):
    start: Number = Field(description="starting value, SI")
    fitted: Number = Field(description="fitted value, SI")
    spread: Number = Field(default=None, alias="spread_per_0.1%_frequency_error",
                           description="1-sigma relative change of the parameter per 0.1 % frequency error "
                           "(null: not seen by the targets)")


class FittedTarget(_Doc):
    mode: int = Field(ge=1)
    target_hz: Number
    fitted_hz: Number
    residual: Number = Field(description="f_fit / f_target - 1")


class CalibrateDocument(_Doc):
    """``tbmdyn calibrate --json``: fitted parameters and target frequencies."""

    parameters: dict[str, FittedParameter]
    targets: list[FittedTarget]
    singular_values: list[Number]
    sensitivity: list[list[Number]] = Field(description="d ln f / d ln p, targets x parameters")
    success: bool
    message: str


class SeedValue(_Doc):
    seed: int
    value: Number


class Refit(_Doc):
    seed: int
    x: Number
    value: Number


class Evaluation(_Doc):
    x: Number
    value: Number


class OptimizeDocument(_Doc):
    """``tbmdyn optimize --json``: a bounded optimum with its spread over load seeds."""

    parameter: str
    bounds: list[Number] = Field(min_length=2, max_length=2)
    metric: str
    goal: str = Field(pattern="^(minimize|maximize)$")
    seed: int
    optimum: Number
    value: Number = Field(description="metric at the optimum, in the metric's unit (SI)")
    evaluations: int
    converged: bool
    message: str
    at_bound: bool
    value_mean_over_seeds: Number
    value_std_over_seeds: Number
    optimum_std_over_seeds: Number
    repeats: list[SeedValue]
    refits: list[Refit]
    history: list[Evaluation]
    paper_optimum: Number


class SummaryRow(_Doc):
    body: str
    component: str = Field(description="a DOF direction, or 'radial'")
    mean: Number
    rms: Number = Field(description="RMS about the mean")
    p2p: Number = Field(description="peak-to-peak")
    max_abs: Number = Field(description="max |x|")
    unit: str = Field(pattern="^(m|rad)$", description="SI unit of this row: m (translations, radial) or rad")


class SimulateSummaryDocument(_Doc):
    """``tbmdyn simulate --summary-json``: the printed per-body table, in SI (m, rad; unit per row)."""

    seed: int
    transient_s: Number
    units: str = Field(pattern="^SI$", description="'SI': every row in its unit (m or rad)")
    rows: list[SummaryRow]


class FrfChannel(_Doc):
    name: str = Field(description="input or output name, e.g. F_L, center.z, pinion1-ring.mesh")
    unit: str = Field(description="SI unit, e.g. m, rad/s^2, N, N*m")


class FrfPeak(_Doc):
    output: str
    input: str
    rank: int = Field(ge=1, description="1: the largest peak of the pair")
    frequency_hz: Number = Field(description="refined by a parabola in ln |H|")
    magnitude: Number = Field(description="|H|, in unit")
    phase_deg: Number
    unit: str = Field(description="output_unit/input_unit")


class FrfDocument(_Doc):
    """``tbmdyn frf --json``: band, inputs, outputs, natural frequencies, mesh harmonics and peaks."""

    band_hz: list[Number] = Field(min_length=2, max_length=2, description="[lo, hi], Hz")
    n_frequencies: int = Field(ge=1)
    method: str = Field(pattern="^(modal|direct)$")
    inputs: list[FrfChannel]
    outputs: list[FrfChannel]
    natural_frequencies_hz: list[Number] = Field(description="damped natural frequencies in the band, Hz")
    mesh_harmonics_hz: list[Number] = Field(description="mesh harmonics at the operating speed in the band, Hz")
    peaks: list[FrfPeak]
    machine: str
    speed_rpm: Number
    mesh_frequency_hz: Number
    system: str = Field(description="which matrices the FRFs are of")
    modal_cutoff_hz: Number = Field(default=None, description="with --cutoff: the modes kept, Hz")


class LifePart(_Doc):
    part: str = Field(description="pinion{j}.root, pinion{j}.flank, bearing, split{i}.joint, beam")
    load: str = Field(description="the governing internal load, e.g. mesh3")
    damage_per_hour: Number = Field(description="Miner damage per hour of boring, 1/h")
    life_hours: Number = Field(description="1 / damage per hour, h (null: no damage)")
    band_edges: list[Number] = Field(description="edges of the equal bands of the stress range (or load), band_unit")
    band_shares: list[Number] = Field(description="share of the damage from each band")
    band_unit: str = Field(description="MPa (stress range) or kN (bearing load)")
    assumptions: list[str] = Field(description="the machine-file keys the life depends on")


class LifeDocument(_Doc):
    """``tbmdyn life --json``: damage and life of every part."""

    parts: list[LifePart]
    responses: list[str] = Field(description="the datasets read (empty: the machine was run)")
    hours: list[Number] | None = Field(description="hours of boring per response (--mix), else null")


class EventMesh(_Doc):
    mesh: int = Field(ge=1)
    peak_force_n: Number
    min_force_n: Number = Field(description="negative: back flank")
    dynamic_factor: Number
    contact_lost: bool
    first_contact_loss_s: Number = Field(description="null: contact kept")
    impacts: int = Field(ge=0)
    first_impact_s: Number
    back_impacts: int = Field(ge=0)


class EventSummary(_Doc):
    event: str = Field(description="the scenario with its parameters as used ('steady' without one)")
    backlash_m: Number
    duration_s: Number
    peak_mesh_force_n: Number
    dynamic_factor: Number = Field(description="peak over static mesh force")
    contact_lost: bool
    first_contact_loss_s: Number
    events: int = Field(ge=0, description="number of flank changes")
    peak_bearing_radial_n: Number
    static_bearing_radial_n: Number
    peak_bearing_axial_n: Number
    static_bearing_axial_n: Number
    peak_shaft_torque_nm: Number
    static_shaft_torque_nm: Number
    meshes: list[EventMesh]


class EventsDocument(RootModel[list[EventSummary]]):
    """``tbmdyn events --json``: one summary per event, SI."""


class IdentifiedMode(_Doc):
    frequency_hz: Number
    damping_ratio: Number
    poles: int = Field(ge=0, description="stable poles in the cluster")
    frequency_spread: Number
    kind: str = Field(pattern="^(mode|harmonic)$", description="a structural mode, or a periodic line")
    harmonic: str = Field(description="the line it is, e.g. 'gear mesh x1' ('' for a mode)")
    fdd_frequency_hz: Number = Field(
        description="the frequency-domain decomposition's peak of the first singular value in the mode's "
                    "half-power band (null: none, or a harmonic)")
    fdd_mac: Number = Field(description="MAC of the first singular vector at that peak with the mode's shape")


class ModelPair(_Doc):
    model_mode: str = Field(description="the model mode group, e.g. '8' or '3-7' (1-based)")
    multiplicity: int = Field(ge=1, description="model modes in the group")
    model_hz: Number
    model_damping: Number
    observed: bool = Field(description="the sensors see the group")
    identified_hz: Number = Field(description="null: not identified")
    identified_damping: Number
    difference: Number = Field(description="identified / model - 1")
    mac: Number
    status: str = Field(pattern="^(identified|missed|not excited|not observable|not separable)$",
                        description="what the record can show of the group (docs/model.md §17)")
    load_share: Number = Field(description="|shape on the loaded DOFs| / |shape|: 0 means not excited")
    neighbour_mac: Number = Field(description="subspace MAC with the overlapping excited groups at the sensors")


class ObservabilityRow(_Doc):
    model_mode: str = Field(description="the model mode group, e.g. '8' or '3-7' (1-based)")
    model_hz: Number
    model_damping: Number
    excited: bool = Field(description="the machine's cutting loads reach the group")
    crb: Number = Field(
        description="relative 1-sigma Cramér-Rao bound of its frequency, sigma_f / f, with the shapes, the modal "
                    "forces and the noise levels unknown (null: not excited)")
    crb_known_shapes: Number = Field(description="the same bound with the sensor shapes known")
    expected_mac: Number = Field(
        description="upper bound of the expected MAC of its identified shape (null: not excited)")
    mac_probability: Number = Field(
        description="upper bound of the probability that its identified shape reaches MAC 0.9 (null: not excited)")
    snr: Number = Field(description="its half-power-band power over the noise there, summed over the channels")
    observable: bool = Field(description="confidence x crb <= tolerance and mac_probability >= P(|z| <= confidence), "
                                               "0.9973 for 3 (docs/model.md §17)")
    reason: str = Field(description="why not observable, naming the bound that fails ('' when observable)")


class CompareDocument(_Doc):
    """``tbmdyn compare --json``: the identified modes and their pairing with the model's."""

    record: str
    sample_rate_hz: Number
    findings: list[str]
    identified: list[IdentifiedMode]
    pairs: list[ModelPair]
    mac: list[list[Number]] = Field(description="MAC, identified modes (kind 'mode') x model groups")
    observability: list[ObservabilityRow] | None = Field(
        description="the Cramér-Rao rule per model group (null: not computed, e.g. no model sensors)")


class ModelModalDocument(_Doc):
    """``tbmdyn modal -m MODEL.toml --json``: the modes of a drivetrain model file."""

    model: str
    dofs: list[str] = Field(description="DOF labels of the solved system (constraints applied), matrix order")
    full_dofs: list[str] = Field(description="every DOF of the model file")
    condensed_dofs: list[str]
    constraints: list[str]
    frequencies_hz: list[Number]
    rigid_modes: list[int]
    modes: list[ModeRecord]


DOCUMENTS: dict[str, type[BaseModel]] = {
    "params": ParamsDocument,
    "modal": ModalDocument,
    "static": StaticDocument,
    "calibrate": CalibrateDocument,
    "optimize": OptimizeDocument,
    "simulate-summary": SimulateSummaryDocument,
    "frf": FrfDocument,
    "life": LifeDocument,
    "events": EventsDocument,
    "compare": CompareDocument,
    "modal-model": ModelModalDocument,
}
"""Document name -> its model; its schema in ``docs/schemas/`` is named after the key (``modal.schema.json``)."""


def schema_of(name: str) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of document ``name`` (a key of :data:`DOCUMENTS`).

    Examples
    --------
    >>> schema_of("static")["properties"]["motor_torque_nm"]["anyOf"]
    [{'type': 'number'}, {'type': 'null'}]
    """
    schema = DOCUMENTS[name].model_json_schema(by_alias=True)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": f"tbmdyn/{name}.schema.json",
            **schema}


def schema_text(name: str) -> str:
    """The schema of ``name`` as the text of its published file."""
    return json.dumps(schema_of(name), indent=1, sort_keys=True, ensure_ascii=False) + "\n"


def write_schemas(folder: Path) -> list[Path]:
    """Write every document's schema into ``folder``; the paths written."""
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name in DOCUMENTS:
        path = folder / f"{name}.schema.json"
        path.write_text(schema_text(name), encoding="utf-8")
        out.append(path)
    return out


if __name__ == "__main__":  # make schemas
    for written in write_schemas(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/schemas")):
        sys.stdout.write(f"wrote {written}\n")
