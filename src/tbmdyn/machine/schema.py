"""The machine file: every section, every parameter with its default, unit and provenance.

Defaults are the paper's 8.53 m main-beam TBM as specified in docs/model.md. Provenance tags:
``[T1]``/``[T2]``/``[T4]``/``[T6]`` paper tables, ``[§x]`` paper sections, ``[lit: ...]`` other
published sources, ``[derived: ...]`` computed from other values, ``[assumed]`` engineering
judgement (shown to the user as such), ``[calibrated: ...]`` chosen to reproduce a paper figure.

Frame (docs/model.md §1): Z along the tunnel axis towards the face, X horizontal, Y vertical up.
Azimuths are measured from +X towards +Y.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from tbmdyn.machine.fields import (
    AdvanceRate,
    Angle,
    Displacement,
    Duration,
    Elevation,
    Frequency,
    Inertia,
    Length,
    Mass,
    OptionalForce,
    OptionalInertia,
    Power,
    Section,
    Speed,
    Stiffness,
    Stress,
    TorsionalStiffness,
    param,
)
from tbmdyn.machine.life_schema import Life

MAX_CUTTERS = 2000
"""Most cutters of a layout (generated or read); a real cutterhead has fewer than 100."""
PAPER_PINION_AZIMUTHS_DEG = [26.0, 52.0, 128.0, 154.0, 206.0, 232.0, 308.0, 334.0]


def _distinct_azimuths(key: str, azimuths: list[float]) -> None:
    """Two bodies at the same azimuth (modulo 360 deg) are refused."""
    seen: dict[float, float] = {}
    for a in azimuths:
        norm = round(a % 360.0, 9) % 360.0
        if norm in seen:
            raise ValueError(f"{key}: azimuth {a:g} deg repeats {seen[norm]:g} deg (each body needs its own)")
        seen[norm] = a


class Cutterhead(Section):
    """Cutterhead: a center block and ``split_count`` edge splits (docs/model.md §2, §3)."""

    diameter: Length = param(8.53, "[§3.1]", "boring diameter", gt=0)
    split_count: int = param(4, "[§2.1]", "number of edge splits around the center block", ge=0, le=64)
    split_azimuths_deg: list[Angle] = param(
        [90.0, 180.0, 0.0, 270.0], "[§2.1: upper, left, right, lower]",
        "azimuth of each split (deg from +X towards +Y), one per split")
    split_mass: Mass = param(1.74e4, "[T1]", "mass of each split m_i", gt=0)
    split_inertia_z: Inertia = param(
        0.0, "[assumed: point mass]",
        "polar inertia of each split about its own centre (adds I/a_L^2 to its tangential mass)", ge=0)
    center_mass: Mass = param(5.91e4, "[T1]", "center block mass m_L", gt=0)
    center_inertia_z: OptionalInertia = param(
        None, "[derived: 1/2*m_L*a_L^2]", "center block polar inertia I_L (omit to derive)", gt=0)
    center_inertia_xy: OptionalInertia = param(
        None, "[derived: 1/4*m_L*a_L^2 + m_L*h^2/12]",
        "center block overturning inertia I_Lx = I_Ly (omit to derive)", gt=0)
    center_thickness: Length = param(1.5, "[assumed]", "axial thickness h of the center block", gt=0)
    split_radius: Length = param(2.3, "[assumed]", "radius a_L where splits attach to the center block",
                                 gt=0)
    split_radial_stiffness: Stiffness = param(1.0e10, "[T1 K_Li translational]",
                                              "split-center stiffness along the split's radius", gt=0)
    split_tangential_stiffness: Stiffness = param(1.0e10, "[T1 K_Li translational]",
                                                  "split-center tangential stiffness", gt=0)
    split_axial_stiffness: Stiffness = param(2.5e10, "[T1 K_Li axial]", "split-center axial stiffness",
                                             gt=0)
    center_ring_radial_stiffness: Stiffness = param(1.0e11, "[T1 K_eqy]",
                                                    "center block-ring gear stiffness, x and y each", gt=0)
    center_ring_axial_stiffness: Stiffness = param(
        8.0e10, "[T1 K_eqLb]", "center-ring axial stiffness in total (four springs of k/4 at r_br)", gt=0)
    center_ring_torsional_stiffness: TorsionalStiffness = param(
        6.06e12, "[T1 k_rLQ]", "center block-ring gear torsional stiffness", gt=0)

    @model_validator(mode="after")
    def _azimuths_match_count(self) -> Cutterhead:
        if len(self.split_azimuths_deg) != self.split_count:
            raise ValueError(
                f"split_azimuths_deg: lists {len(self.split_azimuths_deg)} azimuths but "
                f"split_count is {self.split_count}")
        _distinct_azimuths("split_azimuths_deg", self.split_azimuths_deg)
        return self


class BearingRollers(Section):
    """Roller geometry of the main bearing; when given, Eqs. 11-16 set its stiffness (docs/model.md §5)."""

    axial_rollers: int = param(2 * 180, "[assumed]", "rollers carrying thrust (both axial rows)", gt=0, le=100_000)
    radial_rollers: int = param(200, "[assumed]", "rollers in the radial row", gt=0, le=100_000)
    roller_length: Length = param(0.07, "[assumed]", "effective contact length l_e", gt=0)
    roller_diameter: Length = param(0.07, "[assumed]", "effective roller diameter D_w", gt=0)
    contact_angle_deg: Angle = param(90.0, "[§2.3.2]", "contact angle of the axial rows", gt=0, le=90)
    exponent: float = param(10.0 / 9.0, "[§2.3.2 n = 1.11]", "load-deflection exponent n", gt=1, le=10)
    radial_load: OptionalForce = param(
        None, "[derived: g*(cutterhead + ring mass)]",
        "static radial load (omit: weight of the supported mass)", gt=0)


class Ring(Section):
    """Large ring gear with the rotating main-bearing ring, and the main bearing itself."""

    mass: Mass = param(846.0, "[T1 as published; low for a 3.8 m ring]", "ring gear mass m_b", gt=0)
    teeth: int = param(174, "[T4]", "ring gear teeth Z_g", gt=0, le=10_000)
    inertia_z: OptionalInertia = param(None, "[derived: m_b*r_g^2]", "ring polar inertia (omit to derive)",
                                       gt=0)
    inertia_xy: OptionalInertia = param(None, "[derived: 1/2*m_b*r_g^2]",
                                        "ring overturning inertia (omit to derive)", gt=0)
    bolt_radius: Length = param(1.9, "[assumed ~ r_g]", "bearing/bolt radius r_br of the axial springs",
                                gt=0)
    bearing_radial_stiffness: Stiffness = param(2.0e10, "[T1 K_eqb]",
                                                "main bearing radial stiffness, x and y each", gt=0)
    bearing_axial_stiffness: Stiffness = param(
        3.6e11, "[T1 K_eqbs]", "main bearing axial stiffness in total (four springs at r_br)", gt=0)
    bearing_rollers: BearingRollers | None = param(
        None, "[model §5]", "roller geometry; when present the bearing stiffness is computed (Eqs. 11-16)")
    bearing_model: Literal["linear", "roller"] = param(
        "linear", "[model §5]", "main bearing in the nonlinear time response: its linearization, or the roller "
        "law of Eqs. 11-16 (needs [ring.bearing_rollers]; its defaults if absent)")

    @model_validator(mode="after")
    def _roller_geometry(self) -> Ring:
        if self.bearing_model == "roller" and self.bearing_rollers is None:
            self.bearing_rollers = BearingRollers()
        return self


class Shell(Section):
    """Support shell (cutterhead support)."""

    mass: Mass = param(6.2e4, "[T1]", "support shell mass m_s", gt=0)
    ground_radial_stiffness: Stiffness = param(1.0e12, "[T1 K_eqs]", "shell-ground stiffness, x and y",
                                               gt=0)
    beam_axial_stiffness: Stiffness = param(1.0e12, "[T1 K_eqsr]", "shell-main beam axial stiffness",
                                            gt=0)


class Drive(Section):
    """Pinions, motors, gear mesh and speed control (docs/model.md §3, §4, §7)."""

    pinion_count: int = param(8, "[T2]", "number of pinions (and motors)", ge=1, le=64)
    pinion_azimuths_deg: list[Angle] = param(
        list(PAPER_PINION_AZIMUTHS_DEG), "[T2: baseline, the paper's 'symmetric' layout]",
        "azimuth of each pinion (deg from +X towards +Y)")
    module: Length = param(0.022, "[T1]", "gear module", gt=0)
    pinion_teeth: int = param(14, "[T1]", "pinion teeth Z_p", gt=0, le=10_000)
    pressure_angle_deg: Angle = param(20.0, "[T1]", "pressure angle", gt=0, lt=45)
    ring_gear: Literal["internal", "external"] = param(
        "internal", "[assumed]", "pinions inside (internal) or outside (external) the ring gear")
    line_of_action: Literal["positive", "negative"] = param(
        "positive", "[assumed]", "sign of the tangential part of the line of action (drive direction)")
    pinion_mass: Mass = param(167.0, "[T1]", "pinion mass m_p", gt=0)
    pinion_inertia: OptionalInertia = param(None, "[derived: 1/2*m_p*r_p^2]",
                                            "pinion polar inertia (omit to derive)", gt=0)
    pinion_bearing_stiffness: Stiffness = param(2.7e10, "[T1 K_eqp]", "pinion bearing stiffness, h and v",
                                                gt=0)
    mesh_stiffness: Stiffness = param(
        5.0e9, "[assumed: ISO 6336 c'~20 N/(mm*um) x 250 mm face width]", "mean mesh stiffness", gt=0)
    contact_ratio: float | None = param(
        None, "[derived: gear geometry, model §4]",
        "transverse contact ratio epsilon (omit to compute it from the gear geometry)", ge=1, lt=2)
    addendum_coefficient: float = param(1.0, "[assumed: ISO 53 standard basic rack]",
                                        "addendum of both gears in modules, h_a*", gt=0)
    pinion_profile_shift: float = param(0.0, "[assumed: standard gears]", "pinion profile shift x_p (modules)")
    ring_profile_shift: float = param(0.0, "[assumed: standard gears]", "ring gear profile shift x_g (modules)")
    mesh_stiffness_ratio: float = param(0.6, "[assumed]", "single/double contact stiffness k_min/k_max",
                                        gt=0, le=1)
    mesh_model: Literal["time-varying", "constant"] = param(
        "time-varying", "[model §4]", "mesh stiffness in the time response")
    transmission_error: Displacement = param(
        0.0, "[assumed]", "amplitude of the static transmission error (0: none)", ge=0)
    backlash: Displacement = param(
        1.0e-3, "[assumed: 2/3 (0.06 + 0.0005 a + 0.03 m) mm, a usual minimum for industrial gears, model §4]",
        "backlash along the line of action (the nonlinear time response's dead zone; 0: none)", ge=0)
    motor_inertia: Inertia = param(
        1222.2, "[calibrated: lowest motor torsion mode of the coupled model at the paper's 8.8 Hz, model §2]",
        "motor + gearbox inertia referred to the pinion shaft", gt=0)
    motor_shaft_stiffness: TorsionalStiffness = param(
        4.09e6, "[T1; T6 hollow long shaft]", "motor-pinion shaft torsional stiffness", gt=0)
    reducer: Literal["lumped", "planetary"] = param(
        "lumped", "[§2.1: the paper lumps motor and gearbox into the motor and its shaft]",
        "between motor and pinion: the paper's lumped shaft, or a rigid planetary reducer (its output "
        "inertia a DOF of its own, the motor coupling's compliance seen through the ratio)")
    reducer_ratio: float = param(30.0, "[assumed: TBM planetary reducers 20-40]",
                                 "planetary reducer ratio i_r, motor speed / pinion speed", gt=1, le=1000)
    reducer_output_inertia: Inertia = param(
        150.0, "[assumed: carrier and planets reflected to the output]",
        "reducer inertia at the pinion shaft, taken out of motor_inertia (the total is kept)", gt=0)
    reducer_input_stiffness: TorsionalStiffness = param(
        2.0e5, "[assumed: motor coupling and sun shaft]",
        "torsional stiffness motor rotor - sun, at motor speed (enters times i_r^2)", gt=0)
    drive_power: Power = param(3.44e6, "[§3.1]", "installed drive power", gt=0)
    speed_loop_bandwidth_hz: Frequency = param(0.5, "[assumed: well below the first elastic mode]",
                                           "speed controller bandwidth", gt=0)
    speed_loop_damping_ratio: float = param(0.7, "[assumed]", "speed controller damping ratio", gt=0, le=100)

    @model_validator(mode="after")
    def _azimuths_match_count(self) -> Drive:
        if self.reducer == "planetary" and not self.reducer_output_inertia < self.motor_inertia:
            raise ValueError(f"reducer_output_inertia ({self.reducer_output_inertia} kg*m^2) must be below "
                             f"motor_inertia ({self.motor_inertia} kg*m^2), which includes it")
        if len(self.pinion_azimuths_deg) != self.pinion_count:
            raise ValueError(
                f"pinion_azimuths_deg: lists {len(self.pinion_azimuths_deg)} azimuths but "
                f"pinion_count is {self.pinion_count}")
        _distinct_azimuths("pinion_azimuths_deg", self.pinion_azimuths_deg)
        return self


class Propulsion(Section):
    """Main beam, propulsion cylinders and gripper shoes (docs/model.md §3, paper Eqs. 8-10)."""

    beam_mass: Mass = param(6.52e4, "[T2: 2.17e4 + 2.2e4 + 2.15e4]", "main beam mass m_r", gt=0)
    beam_ground_stiffness: Stiffness = param(5.0e10, "[T2 K_r]", "rear support axial stiffness", gt=0)
    cylinder_count: int = param(2, "[§2.1]", "propulsion cylinders (each with a gripper shoe)", ge=0, le=16)
    cylinder_mass: Mass = param(2.0e3, "[assumed]", "mass of each propulsion cylinder m_j", gt=0)
    cylinder_angle_deg: Angle = param(15.0, "[T2]", "cylinder support angle theta", ge=0, lt=90)
    cylinder_stiffness: Stiffness = param(8.0e10, "[T2 K_j; FE check in §2.3.1 gives 4.3e10]",
                                          "beam-cylinder stiffness", gt=0)
    cylinder_gripper_stiffness: Stiffness = param(8.0e10, "[assumed = K_j]", "cylinder-gripper stiffness",
                                                  gt=0)
    gripper_mass: Mass = param(2.25e4, "[T2]", "gripper shoe mass m_X", gt=0)
    gripper_rock_stiffness: Stiffness = param(2.0e10, "[assumed]", "gripper-rock axial stiffness", gt=0)


class Damping(Section):
    """Damping (docs/model.md §6): modal strain energy (default), per-link dashpots, or Rayleigh.

    ``modal``: each undamped mode gets the strain-energy-weighted mean of its links' ratios
    (structural, mesh, shaft, bearing); ``link``: each link a dashpot ``2 xi sqrt(m_e k)``;
    ``rayleigh``: ``alpha M + beta K`` fitted to two frequencies.
    """

    model: Literal["modal", "link", "rayleigh"] = param(
        "modal", "[model §6: modal strain energy]", "damping model: modal, link or rayleigh")
    structural_ratio: float = param(0.02, "[§2.3.3.1]", "structural link damping ratio xi", ge=0, lt=1)
    mesh_ratio: float = param(0.07, "[assumed: mid of 0.03-0.17, §2.3.3.3]", "gear mesh damping ratio",
                              ge=0, lt=1)
    shaft_ratio: float = param(0.005, "[§2.3.3.4]", "motor shaft torsional damping ratio", ge=0, lt=1)
    bearing_ratio: float = param(0.02, "[assumed: = structural; Eqs. 18-20 garbled, model §6]",
                                 "main bearing (ring-shell) damping ratio", ge=0, lt=1)
    rayleigh_ratio: float = param(0.02, "[assumed]", "Rayleigh: damping ratio at both band edges", ge=0,
                                  lt=1)
    rayleigh_band_hz: list[Frequency] = param([5.0, 200.0], "[assumed]",
                                          "Rayleigh: the two frequencies where the ratio is met")

    @model_validator(mode="after")
    def _band_ok(self) -> Damping:
        band = self.rayleigh_band_hz
        if len(band) != 2 or not 0 < band[0] < band[1]:
            raise ValueError("rayleigh_band_hz: needs two increasing positive frequencies")
        return self


class Operation(Section):
    """Operating point and the speed range of the resonance check."""

    speed_rpm: Speed = param(5.6, "[§3.1 rated]", "cutterhead speed", gt=0)
    advance_rate_m_per_h: AdvanceRate = param(3.0, "[§3.1]", "advance (penetration) rate", gt=0)
    speed_range_rpm: list[Speed] = param([1.0, 7.0], "[§4.2]", "speed range of the Campbell check")
    resonance_margin: float = param(0.05, "[assumed]",
                                    "relative margin: an order this close to a natural frequency is flagged",
                                    gt=0, lt=1)
    events: list[str] = param([], "[user]", "operating events of the nonlinear time response, "
                              "NAME:PARAM=VALUE,... (model §16; `tbmdyn events`)")

    @model_validator(mode="after")
    def _range_ok(self) -> Operation:
        lo_hi = self.speed_range_rpm
        if len(lo_hi) != 2 or not 0 < lo_hi[0] < lo_hi[1]:
            raise ValueError("speed_range_rpm: needs two increasing positive speeds")
        return self


class Zone(Section):
    """A rock zone of the face: the rock a cutter meets while its elevation is in [bottom, top)."""

    name: str = param("rock", "[user]", "label of the zone", max_length=200)
    bottom: Elevation = param(-1e3, "[user]", "lower elevation bound (m, Y from the tunnel axis; may be -inf)",
                           allow_inf_nan=True)
    top: Elevation = param(1e3, "[user]", "upper elevation bound (m; may be inf)", allow_inf_nan=True)
    ucs: Stress = param(150e6, "[assumed: the paper gives no rock; model §8]", "uniaxial compressive strength sigma_c",
                        gt=0)
    uts: Stress = param(12.5e6, "[assumed: the paper gives no rock; model §8]", "tensile strength sigma_t", gt=0)

    @model_validator(mode="after")
    def _top_above_bottom(self) -> Zone:
        if not self.top > self.bottom:
            raise ValueError(f"top: {self.top:g} m must be above the bottom {self.bottom:g} m")
        return self


def _soft_over_hard() -> list[Zone]:
    return [
        Zone(name="soft", bottom=0.0, top=1e3, ucs=60e6, uts=6e6),
        Zone(name="hard", bottom=-1e3, top=0.0, ucs=150e6, uts=12.5e6),
    ]


class Cutters(Section):
    """Disc cutters: layout and CSM force model inputs (docs/model.md §8)."""

    layout: str = param("default", "[model §8]", "'default' (generated) or a CSV file of radius,phase,tilt",
                       max_length=4096)
    disc_radius: Length = param(0.2159, "[model §8 check: 17-inch]", "disc cutter radius R", gt=0)
    tip_width: Length = param(0.02, "[model §8 check]", "cutter tip width T", gt=0)
    face_spacing: Length = param(0.085, "[model §8]", "radial spacing of face cutters S", gt=0)
    center_cutters: int = param(8, "[lit: Robbins Dahuofang, 8 center cutters]", "cutters of the center",
                                ge=0, le=1000)
    gauge_cutters: int = param(8, "[assumed]", "gauge cutters at the periphery", ge=0, le=1000)
    arms: int = param(4, "[assumed]", "spiral arms of the face layout (cutter phasing)", ge=1, le=100)
    gauge_tilt_max_deg: Angle = param(60.0, "[assumed]", "tilt of the outermost gauge cutter", ge=0,
                                      lt=90)
    gauge_margin: Length = param(0.02, "[assumed]",
                                 "gap between the outermost gauge cutter's track and the cutterhead radius", ge=0)

    @field_validator("layout")
    @classmethod
    def _default_in_any_case(cls, value: str) -> str:
        return "default" if value.strip().lower() == "default" else value


class Geology(Section):
    """Face zones and the random fluctuation of cutter forces (docs/model.md §8)."""

    zones: list[Zone] = Field(default_factory=_soft_over_hard, min_length=1, max_length=100,
                              description="rock zones by elevation; default soft (60 MPa) over hard (150 MPa)",
                              json_schema_extra={"provenance": "[assumed: soft-over-hard mixed face]"})
    fluctuation_cov: float = param(0.2, "[assumed; log-normal per lit: CJME 10.1186/s10033-019-0411-1]",
                                   "coefficient of variation of each cutter's force", ge=0, le=10)
    correlation_time: Duration = param(0.05, "[assumed]", "correlation time of the fluctuation", gt=0)


class Loads(Section):
    """Cutterhead loads: from cutters in a geology, or a measured series."""

    source: Literal["cutters", "series"] = param("cutters", "[model §8]", "where the loads come from")
    series_file: str = param("", "[user]", "CSV of t,F_L,T_L,M_X,M_Y,F_X,F_Y when source = 'series'",
                            max_length=4096)
    seed: int = param(20250218, "[assumed]", "random seed of the load fluctuation", ge=0, lt=2**63)
    cutters: Cutters = Field(default_factory=Cutters)
    geology: Geology = Field(default_factory=Geology)

    @model_validator(mode="after")
    def _series_named(self) -> Loads:
        if self.source == "series" and not self.series_file:
            raise ValueError("series_file: required when source = 'series'")
        return self


class Solver(Section):
    """Time integration (docs/model.md §9)."""

    dt: Duration = param(1e-4, "[assumed]", "time step", gt=0)
    duration: Duration = param(10.0, "[assumed]", "simulated machine time", gt=0)
    beta: float = param(0.25, "[model §9 average acceleration]", "Newmark beta", gt=0, le=1)
    gamma: float = param(0.5, "[model §9 average acceleration]", "Newmark gamma", gt=0, le=1)
    start: Literal["static", "rest"] = param("static", "[model §9]", "initial state")
    output_every: int = param(10, "[assumed]", "keep every N-th step in the output", ge=1, le=10**9)
    output_filter: Literal["fir", "none"] = param(
        "fir", "[model §9]", "low-pass filter the output before keeping every N-th step (fir) or not (none)")
    scheme: Literal["newmark", "exponential"] = param(
        "newmark", "[model §4]", "time integration: Newmark-beta, or exact propagation between the mesh "
        "switch instants (exponential)")


class Machine(Section):
    """The whole host system. Sections map one-to-one to tables of the TOML file.

    Examples
    --------
    >>> import tbmdyn
    >>> machine = tbmdyn.load_machine(overrides=["operation.speed_rpm=4"])
    >>> machine.operation.speed_rpm, machine.drive.pinion_count
    (4.0, 8)
    """

    name: str = param("paper 8.53 m main-beam TBM", "[§3.1]", "machine label", max_length=200)
    cutterhead: Cutterhead = Field(default_factory=Cutterhead)
    ring: Ring = Field(default_factory=Ring)
    shell: Shell = Field(default_factory=Shell)
    drive: Drive = Field(default_factory=Drive)
    propulsion: Propulsion = Field(default_factory=Propulsion)
    damping: Damping = Field(default_factory=Damping)
    operation: Operation = Field(default_factory=Operation)
    loads: Loads = Field(default_factory=Loads)
    solver: Solver = Field(default_factory=Solver)
    life: Life = Field(default_factory=Life)

    @model_validator(mode="after")
    def _cutters_bounded(self) -> Machine:
        c = self.loads.cutters
        if c.layout == "default":
            n = c.center_cutters + c.gauge_cutters + self.cutterhead.diameter / 2.0 / c.face_spacing
            if n > MAX_CUTTERS:
                raise ValueError(f"loads: the default layout would have about {n:.3g} cutters, more than "
                                 f"{MAX_CUTTERS}: use a larger loads.cutters.face_spacing (now {c.face_spacing:g} m)")
        return self
