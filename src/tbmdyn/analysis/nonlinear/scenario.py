"""A scenario on the machine: the nonlinear time response with backlash through the steady cutting
loads and one operating event, in phases where the event changes the matrices, and its summary:
mesh force peaks and dynamic factors, contact loss and impacts per mesh, bearing and shaft peaks."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from tbmdyn.analysis.forcing import generalized_load
from tbmdyn.analysis.nonlinear.bearing import RollerBearing
from tbmdyn.analysis.nonlinear.coupling import SlipCouplings
from tbmdyn.analysis.nonlinear.events import (
    GRIPPER_SLIP_STAGES,
    Event,
    breakaway_torque,
    check_event,
    event_force,
    tripped_motor,
)
from tbmdyn.analysis.nonlinear.machine_run import TimeDomainSystem, cutting_force, run_nonlinear
from tbmdyn.analysis.nonlinear.result import NonlinearResult
from tbmdyn.analysis.nonlinear.rotation import (
    START_LOAD_FRACTION,
    ReferenceRotation,
    brake_torque,
    center_rotation,
    reference_rotation,
    speed_event,
)
from tbmdyn.analysis.response import DriveControl, controlled_matrices
from tbmdyn.analysis.response_data import ResponseResult
from tbmdyn.errors import InputError
from tbmdyn.model.labels import dof_label, motor_dofs
from tbmdyn.model.tbm import TBMModel


@dataclass
class Phase:
    """From step ``start`` on: the matrices change by ``dK``, ``dC`` and the constant force by ``du``."""

    start: int
    dK: np.ndarray  # noqa: N815 - the matrices' names
    dC: np.ndarray  # noqa: N815
    du: np.ndarray
    anchor: tuple[int, float] | None = None
    """``(i, k)``: a spring ``k`` from DOF ``i`` to ground, unstressed at the state the phase starts
    from (``du[i]`` gets ``k x_i`` there)."""


@dataclass
class EventResult:
    """The nonlinear response of a machine to one scenario (SI units).

    ``result`` holds the histories about the static state ``x_s``; ``static_mesh_force`` (m,) is
    each mesh's force in the static state (N), ``mean_torque`` the balancing torque per motor.
    """

    tbm: TBMModel
    event: Event | None
    backlash: float
    result: NonlinearResult
    x_s: np.ndarray
    static_mesh_force: np.ndarray
    motor_torque: np.ndarray
    mean_torque: float
    events: tuple[Event, ...] = field(default_factory=tuple)
    """Every scenario of the run (``event`` is the first, or None)."""
    dt: float = 0.0
    """The integration step (s); the kept samples are ``output_every`` steps apart."""
    output_every: int = 1
    coupling_torque: np.ndarray | None = None
    """With torque-limiting couplings (``jam:slip_torque``): each shaft's torque (N*m) at the kept
    steps, elastic while stuck, the friction torque while slipping."""
    coupling_slips: int = 0
    """How many times a coupling began to slip."""
    bearing: RollerBearing | None = None
    """The roller main bearing of the run (``ring.bearing_model = "roller"``), else None."""
    rotation: ReferenceRotation | None = None
    """With a speed event (``start-up``, ``emergency-stop``): the reference rotation the
    coordinates are measured from (docs/model.md §16); None: the steady ``Omega t``."""
    rest_time: float | None = None
    """An emergency stop's instant (s) at which the cutterhead came to rest (the rock holds it from
    then); None: it did not within the run, or no stop."""

    def cutterhead_speed(self) -> np.ndarray:
        """The cutterhead's speed (rad/s) at the kept steps: the reference's plus ``center.rz``'s."""
        res = self.result
        omega = 2.0 * np.pi * self.tbm.machine.operation.speed_rpm / 60.0
        ref = np.full(len(res.time), omega) if self.rotation is None else self.rotation.speed(res.time)
        return ref + res.velocity[:, center_rotation(self.tbm)]

    @property
    def label(self) -> str:
        """The scenarios as used, ``; ``-separated (``steady`` without one)."""
        return "; ".join(e.label for e in self.events) if self.events else "steady"

    def link_force(self, name: str) -> np.ndarray:
        """Force (N or N*m) in link ``name`` at the kept steps: ``k g . x`` with ``x = x_s + y``."""
        mats = self.tbm.matrices
        i = mats.link_names.index(name)
        return mats.k[i] * ((self.result.displacement + self.x_s) @ mats.G[i])

    def bearing_loads(self) -> tuple[np.ndarray, np.ndarray]:
        """Main bearing radial force magnitude and axial force (N) at the kept steps (with the
        roller bearing from its law, :meth:`RollerBearing.loads`)."""
        if self.bearing is not None:
            f = self.bearing.loads(self.result.displacement, self.x_s)
            return np.hypot(f[:, 0], f[:, 1]), self.bearing.axial_sign * f[:, 2]
        mats = self.tbm.matrices
        radial = np.hypot(self.link_force("ring-shell.x"), self.link_force("ring-shell.y"))
        axial = sum(self.link_force(n) for n in mats.link_names
                    if n.startswith("ring-shell.") and n not in ("ring-shell.x", "ring-shell.y"))
        return radial, np.asarray(axial)

    def shaft_torque(self) -> np.ndarray:
        """Each motor shaft's torque (N*m), (n_out, N_p)."""
        if self.coupling_torque is not None:
            return self.coupling_torque
        names = [n for n in self.tbm.matrices.link_names if n.endswith(".shaft")]
        return np.column_stack([self.link_force(n) for n in names])

    def summary(self) -> dict[str, Any]:
        """The closing-note figures: per mesh peak force, dynamic factor (peak / static force),
        first contact loss and impact times; peak bearing loads and shaft torques."""
        res = self.result
        ev = res.events()
        meshes = []
        for j in range(res.mesh_force.shape[1]):
            e = ev[ev["mesh"] == j + 1]
            loss = e[e["kind"] == "contact loss"]["time_s"]
            impacts = e[e["kind"].isin(["drive impact", "back impact"])]
            meshes.append({
                "mesh": j + 1, "peak_force_n": float(res.peak_force[0, j]),
                "min_force_n": float(res.peak_force[1, j]),
                "dynamic_factor": float(res.peak_force[0, j] / self.static_mesh_force[j]),
                "contact_lost": bool(len(loss)), "first_contact_loss_s": float(loss.iloc[0]) if len(loss) else None,
                "impacts": len(impacts),
                "first_impact_s": float(impacts["time_s"].iloc[0]) if len(impacts) else None,
                "back_impacts": int((e["kind"] == "back impact").sum())})
        radial, axial = self.bearing_loads()
        shaft = self.shaft_torque()
        return {
            "event": self.label, "backlash_m": self.backlash,
            "duration_s": float(res.time[-1]), "peak_mesh_force_n": float(res.peak_force[0].max()),
            "dynamic_factor": float(np.max(res.peak_force[0] / self.static_mesh_force)),
            "contact_lost": bool((ev["kind"] == "contact loss").any()),
            "first_contact_loss_s": (float(ev[ev["kind"] == "contact loss"]["time_s"].min())
                                     if (ev["kind"] == "contact loss").any() else None),
            "events": int(res.events_total),
            "peak_bearing_radial_n": float(radial.max()), "static_bearing_radial_n": float(radial[0]),
            "peak_bearing_axial_n": float(np.abs(axial).max()), "static_bearing_axial_n": float(abs(axial[0])),
            "peak_shaft_torque_nm": float(np.abs(shaft).max()), "static_shaft_torque_nm": float(np.abs(shaft[0]).max()),
            "meshes": meshes}

    def to_response(self) -> ResponseResult:
        """The run as the usual time-response dataset (:class:`~tbmdyn.analysis.response_data.ResponseResult`,
        docs/formats.md §3): absolute displacements, velocities, the paper's six load resultants at
        the kept steps (a jam's extra load torque included in ``T_L``; an impact acts on its body,
        not on the resultants), and in the attributes the scenarios (``events``), the backlash
        and the event summary (``event_summary``, the JSON of :meth:`summary`)."""
        import json

        from tbmdyn import __version__
        from tbmdyn.excitation.loads import make_loads
        from tbmdyn.machine.describe import commented_toml

        machine = self.tbm.machine
        res = self.result
        loads = make_loads(machine)
        resultants = np.array(loads.body_loads(res.time).resultants, dtype=float)
        mean_tl = float(loads.mean_loads().resultants[1])
        for e in self.events:
            if e.name == "jam":  # the load torque's rise: the negative of the force on center.rz
                i = self.tbm.dofs.index(dof_label("center", "rz"))
                resultants[:, 1] -= event_force(e, self.tbm.dofs, res.time, mean_tl)[:, i]
        attrs = {"config_toml": commented_toml(machine), "seed": int(machine.loads.seed),
                 "tbmdyn_version": __version__, "dt": self.dt, "output_every": self.output_every,
                 "beta": machine.solver.beta, "gamma": machine.solver.gamma, "scheme": "newmark-backlash",
                 "start": "static", "mesh_model": machine.drive.mesh_model,
                 "speed_rpm": machine.operation.speed_rpm, "motor_mean_torque_nm": self.mean_torque,
                 "output_filter": "none", "summary": "the kept samples",
                 "events": self.label, "backlash_m": self.backlash, "bearing_model": machine.ring.bearing_model,
                 "event_summary": json.dumps(self.summary())}
        if self.rotation is not None:  # rotations are measured from this reference (docs/formats.md §16)
            rot = self.rotation
            attrs["reference_rotation"] = json.dumps({
                "speed_before_rad_s": rot.w0, "speed_after_rad_s": rot.w1, "change_start_s": rot.t_change,
                "change_end_s": rot.t_end, "acceleration_rad_s2": rot.acceleration_value})
            if self.rest_time is not None:
                attrs["rest_time_s"] = self.rest_time
        return ResponseResult(time=res.time, dofs=tuple(self.tbm.dofs), displacement=res.displacement + self.x_s,
                              velocity=res.velocity, loads=resultants, static=self.x_s, force=None, attrs=attrs)

    def plot(self):
        """The run's figure (:func:`tbmdyn.analysis.figures.events.plot_event`): mesh forces, shaft
        torques, bearing loads and flank states over time."""
        from tbmdyn.analysis.figures.events import plot_event

        return plot_event(self)

    def to_pandas(self) -> pd.DataFrame:
        """Mesh forces, shaft torques and bearing loads at the kept steps, indexed by time (s)."""
        df = self.result.to_pandas()
        shaft = self.shaft_torque()
        for j in range(shaft.shape[1]):
            df[f"shaft{j + 1}_nm"] = shaft[:, j]
        df["bearing_radial_n"], df["bearing_axial_n"] = self.bearing_loads()
        return df


COUPLING_CHUNK = 64
"""With torque-limiting couplings the run goes in pieces of at most this many steps, each checked
for a change of a coupling's state (the piece is integrated again up to the step before it)."""


def _phases(system: TimeDomainSystem, events: Sequence[Event], dt: float, n_steps: int) -> list[Phase]:
    """The phases of the run: one at step 0, and one for each change of the matrices by an event,
    sorted by start (each phase's change adds to those before it)."""
    tbm, n = system.tbm, len(system.tbm.dofs)
    zero = np.zeros((n, n))
    phases = [Phase(0, zero, zero, np.zeros(n))]
    running = list(system.control.motor_dofs)
    C_now, K_now = system.C, system.K
    trips = sorted((e for e in events if e.name == "motor-trip"), key=lambda e: float(e.params["time"]))
    for event in trips:
        # the tripped motor's loop leaves the time-domain system; with modal damping its C is
        # rebuilt on the modes of the remaining system (docs/model.md §6)
        j = tripped_motor(event, tbm.dofs)
        if j not in running:
            raise InputError(f"motor {event.params['motor']} trips twice", key="event.motor-trip.motor")
        running.remove(j)
        c = system.control
        C_b, K_b = controlled_matrices(tbm, DriveControl(c.stiffness, c.damping, c.mean_torque, tuple(running)))
        du = np.zeros(n)
        du[j] = -c.mean_torque
        phases.append(Phase(min(n_steps, round(float(event.params["time"]) / dt)), K_b - K_now, C_b - C_now, du))
        C_now, K_now = C_b, K_b
    for event in (e for e in events if e.name == "emergency-stop"):
        phases.extend(_stop_phases(system, event, dt, n_steps))
    slipping: set[int] = set()
    for event in (e for e in events if e.name == "gripper-slip"):
        if int(event.params["gripper"]) in slipping:
            raise InputError(f"gripper {event.params['gripper']} slips twice", key="event.gripper-slip.gripper")
        slipping.add(int(event.params["gripper"]))
        start = min(n_steps, round(float(event.params["time"]) / dt))
        mats = tbm.matrices
        i = mats.link_names.index(f"gripper{int(event.params['gripper'])}-rock.z")
        g = mats.G[i]
        ramp = round(float(event.params["ramp"]) / dt)
        drop = (1.0 - float(event.params["fraction"])) * mats.k[i]
        for s in range(1, GRIPPER_SLIP_STAGES + 1):
            phases.append(Phase(min(n_steps, start + round(ramp * (s - 0.5) / GRIPPER_SLIP_STAGES)),
                                -drop / GRIPPER_SLIP_STAGES * np.outer(g, g), zero, np.zeros(n)))
    return sorted(phases, key=lambda ph: ph.start)


def _stop_phases(system: TimeDomainSystem, event: Event, dt: float, n_steps: int) -> list[Phase]:
    """An emergency stop: at its time every drive's torque and speed loop leave, the brakes act
    (``-T_b`` against each motor's rotation); once the cutterhead is at rest (the phase's start is
    set when the run finds it) the brakes end and the rock holds ``center.rz`` by a spring
    unstressed where it is, carrying the mean load torque."""
    tbm, n = system.tbm, len(system.tbm.dofs)
    c = system.control
    C_b, K_b = controlled_matrices(tbm, DriveControl(c.stiffness, c.damping, c.mean_torque, ()))
    r = tbm.rigid_rotation_shape()
    motors = [tbm.dofs.index(d) for d in motor_dofs(tbm.dofs)]
    brake = np.zeros(n)
    brake[motors] = -brake_torque(event) * np.sign(r[motors])
    du = brake.copy()
    du[list(c.motor_dofs)] -= c.mean_torque
    trip = Phase(min(n_steps, round(float(event.params["time"]) / dt)), K_b - system.K, C_b - system.C, du)
    i_c = center_rotation(tbm)
    k_hold = float(event.params["hold"])
    mean_load = system.f_static.copy()
    mean_load[list(c.motor_dofs)] -= c.mean_torque
    du_hold = -brake
    du_hold[i_c] -= float(r @ mean_load) / r[i_c]  # the rock's reaction: the mean load torque
    dK = np.zeros((n, n))
    dK[i_c, i_c] = k_hold
    hold = Phase(n_steps + 1, dK, np.zeros((n, n)), du_hold, anchor=(i_c, k_hold))  # starts at the stop
    return [trip, hold]


def simulate_event(tbm: TBMModel, event: Event | Sequence[Event] | None = None, *, duration: float = 0.5,
                   dt: float | None = None, backlash: float | None = None, output_every: int = 1,
                   force_dt: bool = False) -> EventResult:
    """The nonlinear response of ``tbm`` with backlash to the steady loads and ``event``.

    Parameters
    ----------
    tbm : TBMModel
        The compiled machine (:func:`tbmdyn.build`).
    event : Event or sequence of Event, optional
        A scenario (:func:`tbmdyn.analysis.nonlinear.events.parse_event`), or several acting
        together in one run (their forces add; each motor trips and each gripper slips at most
        once); None: steady boring.
    duration, dt : float
        Machine time and step (s); ``dt`` defaults to the machine's ``solver.dt``.
    backlash : float, optional
        Dead zone of every mesh (m); default the machine's ``drive.backlash``.
    output_every : int
        Keep every N-th step (the peaks are taken over every step).

    Returns
    -------
    EventResult

    Examples
    --------
    >>> import tbmdyn
    >>> from tbmdyn.analysis.nonlinear.events import parse_event
    >>> tbm = tbmdyn.build(tbmdyn.load_machine())
    >>> r = simulate_event(tbm, parse_event("impact:time=0.01,magnitude=500 kN"), duration=0.03)
    >>> r.summary()["peak_bearing_axial_n"] > r.summary()["static_bearing_axial_n"]
    True
    """
    machine = tbm.machine
    dt = machine.solver.dt if dt is None else float(dt)
    b = machine.drive.backlash if backlash is None else float(backlash)
    if not b >= 0:
        raise InputError(f"backlash must be >= 0 m, got {b:g} m", key="drive.backlash")
    if not duration > 0:
        raise InputError(f"duration must be > 0, got {duration:g}", key="duration")
    events = () if event is None else (event,) if isinstance(event, Event) else tuple(event)
    for e in events:
        check_event(e, tbm.dofs, duration, len(motor_dofs(tbm.dofs)), machine.propulsion.cylinder_count)
    from tbmdyn.excitation.loads import make_loads

    mean_loads = make_loads(machine).mean_loads()
    mean_force = generalized_load(tbm, mean_loads)[0]
    system = TimeDomainSystem.build(tbm, mean_force)
    n_steps = round(duration / dt)
    speed = speed_event(events)
    rotation = None if speed is None else reference_rotation(tbm, speed, mean_force)
    cutting = cutting_force(tbm, dt, system.f_static, rotation)
    mean_torque = float(mean_loads.resultants[1])
    f_mesh = system.mesh.frequency_hz
    if rotation is not None and not force_dt and f_mesh * rotation.w1 / rotation.omega * 20 * dt > 1 + 1e-9:
        raise InputError(f"dt {dt:g} s exceeds 1/20 of the mesh period at {speed.params['speed_rpm']:g} rpm",
                         key="event.start-up.speed_rpm")

    phases = _phases(system, events, dt, n_steps)
    forced = [e for e in events if e.name in ("impact", "jam")]
    slip = [float(e.params["slip_torque"]) for e in events if e.name == "jam" and e.params.get("slip_torque")]
    couplings = SlipCouplings.of(tbm, min(slip)) if slip else None
    if couplings is not None and np.abs(couplings.torque(system.x_s[None])).max() >= couplings.slip_torque:
        raise InputError(f"{couplings.slip_torque:g} N*m is below the steady shaft torque "
                         f"{np.abs(couplings.torque(system.x_s[None])).max():g} N*m", key="event.jam.slip_torque")
    parts: list[NonlinearResult] = []
    shafts: list[np.ndarray] = []
    x0 = v0 = None
    if rotation is not None and rotation.load_follows:  # at rest, (almost) without load
        x0 = -(1.0 - START_LOAD_FRACTION) * np.linalg.solve(system.K, mean_force)
        v0 = np.zeros(len(tbm.dofs))
    starts = [ph.start for ph in phases]
    hold = next((ph for ph in phases if ph.anchor is not None), None)
    trip_step = next((min(n_steps, round(float(e.params["time"]) / dt)) for e in events
                      if e.name == "emergency-stop"), n_steps)
    i_c, r_shape = center_rotation(tbm), tbm.rigid_rotation_shape()
    t_rest = np.inf  # an emergency stop's cutterhead at rest from then
    cursor, changed_at, repeats = 0, -1, 0
    while cursor < n_steps or not parts:
        q = max(i for i, st in enumerate(starts) if st <= cursor)
        stop = min(n_steps, next((st for st in starts if st > cursor), n_steps))
        if couplings is not None:  # a change of a coupling's state integrates again from the last one
            stop = min(stop, cursor + COUPLING_CHUNK)
        if rotation is not None:  # while the speed changes, pieces of one mesh frequency
            stop = min(stop, rotation.piece_end(cursor, dt, f_mesh) or stop)
        for ph in phases[: q + 1]:
            if ph.anchor is not None:
                i, k = ph.anchor
                ph.du[i] += k * ((0.0 if x0 is None else x0[i]) + system.x_s[i])
                ph.anchor = None
        dK = sum((p.dK for p in phases[: q + 1]), np.zeros_like(system.K))
        dC = sum((p.dC for p in phases[: q + 1]), np.zeros_like(system.C))
        du = sum((p.du for p in phases[: q + 1]), np.zeros(len(tbm.dofs)))
        if couplings is not None:
            cK, cu = couplings.modification()
            dK, du = dK + cK, du + cu
        const = du - dK @ system.x_s

        def force(i0: int, i1: int, offset: int = cursor, const: np.ndarray = const, cutting=cutting) -> np.ndarray:
            rows = cutting(i0 + offset, i1 + offset) + const
            for e in forced:
                rows += event_force(e, tbm.dofs, np.arange(i0 + offset, i1 + offset) * dt, mean_torque)
            return rows

        mesh = system.mesh if rotation is None else rotation.mesh(system.mesh, cursor * dt, stop * dt)
        sysq = TimeDomainSystem(tbm, system.control, system.M, system.C + dC, system.K + dK, system.f_static,
                                system.x_s, mesh, system.bearing)

        def run(steps: int, sysq: TimeDomainSystem = sysq, force=force, x0=x0, v0=v0,
                cursor: int = cursor) -> NonlinearResult:
            return run_nonlinear(sysq, force, duration=max(steps, 1) * dt, dt=dt, backlash=b, force_dt=force_dt,
                                 output_every=1, x0=x0, v0=v0, t0=cursor * dt)

        part = run(stop - cursor)
        if hold is not None and cursor >= trip_step:
            # an emergency stop: the cutterhead comes to rest where its speed reaches 0
            w = rotation.speed(part.time) + part.velocity[:, i_c]
            rest = np.flatnonzero(w[1:] <= 0.0)
            if len(rest):
                k = int(rest[0]) + 1
                k = k if -w[k] < w[k - 1] else k - 1
                if k >= 1:
                    part = run(k)
                    parts.append(part)
                    x0, v0 = part.x_final, part.v_final
                    cursor += k
                # the reference stops there: the coordinates take over its speed
                v0 = (np.zeros(len(tbm.dofs)) if v0 is None else v0) + r_shape * float(rotation.speed(cursor * dt))
                rotation, t_rest = rotation.stopped_at(cursor * dt), cursor * dt
                cutting = cutting_force(tbm, dt, system.f_static, rotation)
                hold.start = cursor
                phases.sort(key=lambda ph: ph.start)
                starts = [ph.start for ph in phases]
                hold = None
                continue
        found = None if couplings is None else couplings.first_change(part.displacement + system.x_s,
                                                                      part.velocity)
        if found is not None:  # integrate again up to the step before the change, which starts a phase there
            r, which = found
            repeats = repeats + 1 if r == 1 and cursor == changed_at else 0
            if repeats > 3:  # the states keep changing at this step: integrate one step in the last ones
                r, repeats = 2, 0
            changed_at = cursor + r - 1
            if r > 1:
                part = run(r - 1)
            x_at = part.displacement[-1] + system.x_s if r > 1 else part.displacement[0] + system.x_s
            if r > 1:
                parts.append(part)
                shafts.append(couplings.torque(part.displacement + system.x_s))
                x0, v0 = part.x_final, part.v_final
                cursor += r - 1
            couplings.change(which, x_at)
            continue
        x0, v0 = part.x_final, part.v_final
        parts.append(part)
        if couplings is not None:
            shafts.append(couplings.torque(part.displacement + system.x_s))
        cursor = max(stop, cursor + 1)
    result = _join(parts, output_every)
    shaft = None if couplings is None else np.concatenate(
        [h if q == 0 else h[1:] for q, h in enumerate(shafts)])[::output_every]
    motor = system.motor_torque(result.displacement, result.velocity)
    for e in events:
        if e.name == "motor-trip":
            after = result.time >= min(n_steps, round(float(e.params["time"]) / dt)) * dt
            motor[after, int(e.params["motor"]) - 1] = 0.0
        if e.name == "emergency-stop":
            t_trip = min(n_steps, round(float(e.params["time"]) / dt)) * dt
            sense = np.sign(r_shape[[tbm.dofs.index(d) for d in motor_dofs(tbm.dofs)]])
            motor[result.time >= t_trip] = -brake_torque(e) * sense
            motor[result.time > t_rest] = 0.0
    static_force = system.mesh.k_mean * system.mesh.preload
    return EventResult(tbm, events[0] if events else None, b, result, system.x_s, static_force, motor,
                       system.control.mean_torque, events, dt, output_every, shaft,
                       0 if couplings is None else couplings.slips, system.bearing, rotation,
                       None if not np.isfinite(t_rest) else float(t_rest))


def _join(parts: list[NonlinearResult], output_every: int) -> NonlinearResult:
    """One result from the phases (each kept every step; each after the first drops its first row,
    the previous one's end), thinned to every ``output_every``-th step."""
    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(p, name) if q == 0 else getattr(p, name)[1:] for q, p in enumerate(parts)])

    keep = slice(None, None, output_every)
    last = parts[-1]
    return NonlinearResult(
        time=cat("time")[keep], displacement=cat("displacement")[keep], velocity=cat("velocity")[keep],
        mesh_force=cat("mesh_force")[keep], contact=cat("contact")[keep],
        peak_force=np.stack([np.max([p.peak_force[0] for p in parts], axis=0),
                             np.min([p.peak_force[1] for p in parts], axis=0)]),
        event_time=np.concatenate([p.event_time for p in parts]),
        event_mesh=np.concatenate([p.event_mesh for p in parts]),
        event_state=np.concatenate([p.event_state for p in parts]),
        events_total=sum(p.events_total for p in parts), x_final=last.x_final, v_final=last.v_final,
        a_final=last.a_final, t_final=last.t_final, steps=sum(p.steps for p in parts),
        bearing_coordinates=None if last.bearing_coordinates is None else cat("bearing_coordinates")[keep])


def jam_breakaway(tbm: TBMModel, event: Event) -> float:
    """The breakaway torque (N*m) a jam on ``tbm`` ramps to."""
    from tbmdyn.excitation.loads import make_loads

    return breakaway_torque(event, float(make_loads(tbm.machine).mean_loads().resultants[1]))


__all__ = ["EventResult", "Phase", "jam_breakaway", "simulate_event"]
