"""Operating events as named, parametrised scenarios on top of the steady loads (docs/model.md §16):
the grammar ``NAME:PARAM=VALUE,...``, the defaults, the checks, and what each does to the run
(an extra force, or a change of the matrices from a time on)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tbmdyn.errors import InputError
from tbmdyn.machine.units import parse_quantity
from tbmdyn.model.labels import dof_label, motor_dofs

HOLD_STIFFNESS = 3.5e10
"""After an emergency stop the rock holds the cutterhead (``center.rz``) by this torsional stiffness,
N*m/rad [assumed: the mean load torque of the default machine within 0.1 mrad]."""

START_LOADS = ("speed", "full")
"""A start-up's cutting load: rising with the speed (``speed``: the thrust is brought up with the
rotation) or at its full value from the start (``full``: the drive holds it at rest)."""

SCENARIOS: dict[str, dict[str, tuple[str, object]]] = {
    "impact": {"time": ("s", 0.1), "duration": ("s", 0.01), "magnitude": ("N", 5.0e5),
               "body": ("body", "split1"), "direction": ("dof", "z")},
    "jam": {"time": ("s", 0.1), "ramp": ("s", 0.05), "breakaway": ("N*m", None), "slip_torque": ("N*m", None)},
    "motor-trip": {"time": ("s", 0.1), "motor": ("int", 1)},
    "gripper-slip": {"time": ("s", 0.1), "ramp": ("s", 0.05), "fraction": ("1", 0.1), "gripper": ("int", 1)},
    "start-up": {"time": ("s", 0.0), "ramp": ("s", 2.0), "speed_rpm": ("rpm", None), "load": ("load", "speed")},
    "emergency-stop": {"time": ("s", 0.1), "brake": ("N*m", 0.0), "hold": ("N*m/rad", HOLD_STIFFNESS)},
}
"""Each scenario's parameters: (SI unit or kind, default). ``jam.breakaway`` defaults to twice the
mean load torque [assumed]; ``jam.slip_torque`` (none by default) puts a torque-limiting coupling
in every motor shaft that slips above it; ``impact.magnitude`` is the force of the rock on the machine, acting
against the DOF's positive direction (a boulder pushes a split back from the face: ``-z``).
``start-up.speed_rpm`` defaults to the operation speed; ``emergency-stop.brake`` is the braking
torque of each motor at its shaft (0: the motors coast)."""

JAM_BREAKAWAY_FACTOR = 2.0
"""Default breakaway torque of a jam, in multiples of the mean load torque [assumed]."""

GRIPPER_SLIP_STAGES = 8
"""A gripper slip's stiffness ramp is applied in this many equal stages (piecewise constant)."""


@dataclass(frozen=True)
class Event:
    """One scenario with its parameters in SI units (``body``/``direction`` as text)."""

    name: str
    params: dict[str, object] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """``name:key=value,...`` of the parameters as used (SI)."""
        text = ",".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in self.params.items()
                        if v is not None)
        return f"{self.name}:{text}"


def _value(text: str, kind: str, key: str) -> object:
    if kind in ("body", "dof", "load"):
        return text
    if kind == "int":
        try:
            return int(text)
        except ValueError:
            raise InputError(f"expected a whole number, got {text!r}", key=key) from None
    try:
        value = float(text)
    except ValueError:
        try:
            value = parse_quantity(text, kind if kind != "1" else "")
        except Exception as exc:  # the unit parser's own message
            raise InputError(str(exc), key=key) from None
    if not np.isfinite(value):
        raise InputError(f"{text!r} is not a finite number", key=key)
    return value


def parse_event(spec: str, key: str = "event") -> Event:
    """Read ``NAME:PARAM=VALUE,...`` (or ``NAME``); unknown names and parameters are errors.

    >>> parse_event("impact:magnitude=500 kN,duration=10 ms").params["magnitude"]
    500000.0
    """
    name, _, rest = spec.strip().partition(":")
    name = name.strip()
    if name not in SCENARIOS:
        raise InputError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}", key=key)
    spec_params = SCENARIOS[name]
    params = {k: d for k, (_, d) in spec_params.items()}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        k, eq, v = item.partition("=")
        k = k.strip()
        if not eq or k not in spec_params:
            raise InputError(f"{name}: unknown parameter {k!r} (expected PARAM=VALUE with PARAM one of "
                             f"{', '.join(spec_params)})", key=key)
        params[k] = _value(v.strip(), spec_params[k][0], f"{key}.{name}.{k}")
    return Event(name, params)


def check_event(event: Event, dofs: tuple[str, ...], duration: float, n_motors: int, n_grippers: int,
                key: str = "event") -> None:
    """Refuse parameters the machine or the run cannot have (one line naming the parameter)."""
    p = event.params
    where = f"{key}.{event.name}"
    t = float(p["time"])
    if not 0.0 <= t < duration:
        raise InputError(f"time {t:g} s lies outside the run of {duration:g} s", key=f"{where}.time")
    for name in ("duration", "ramp"):
        if name in p and not float(p[name]) > 0:
            raise InputError(f"must be > 0 s, got {float(p[name]):g}", key=f"{where}.{name}")
    if event.name == "impact":
        label = dof_label(str(p["body"]), str(p["direction"]))
        if label not in dofs:
            raise InputError(f"body {p['body']!r} has no DOF {p['direction']!r} (no {label} in the model)",
                             key=f"{where}.body")
        if not float(p["magnitude"]) > 0:
            raise InputError("must be > 0 N", key=f"{where}.magnitude")
    if event.name == "jam" and p["breakaway"] is not None and not float(p["breakaway"]) > 0:
        raise InputError("must be > 0 N*m", key=f"{where}.breakaway")
    if event.name == "jam" and p.get("slip_torque") is not None and not float(p["slip_torque"]) > 0:
        raise InputError("must be > 0 N*m", key=f"{where}.slip_torque")
    if event.name == "start-up":
        if p["load"] not in START_LOADS:
            raise InputError(f"must be one of {', '.join(START_LOADS)}, got {p['load']!r}", key=f"{where}.load")
        if p["speed_rpm"] is not None and not float(p["speed_rpm"]) > 0:
            raise InputError("must be > 0 rpm", key=f"{where}.speed_rpm")
    if event.name == "emergency-stop":
        if not float(p["brake"]) >= 0:
            raise InputError(f"must be >= 0 N*m, got {float(p['brake']):g}", key=f"{where}.brake")
        if not float(p["hold"]) > 0:
            raise InputError(f"must be > 0 N*m/rad, got {float(p['hold']):g}", key=f"{where}.hold")
    if event.name == "motor-trip" and not 1 <= int(p["motor"]) <= n_motors:
        raise InputError(f"motor {p['motor']} does not exist (1..{n_motors})", key=f"{where}.motor")
    if event.name == "gripper-slip":
        if not 1 <= int(p["gripper"]) <= n_grippers:
            raise InputError(f"gripper {p['gripper']} does not exist (1..{n_grippers})", key=f"{where}.gripper")
        if not 0.0 < float(p["fraction"]) <= 1.0:
            raise InputError(f"must lie in (0, 1], got {float(p['fraction']):g}", key=f"{where}.fraction")


EVENT_TAIL = 0.4
"""A run shown for an event goes on this long (s) after the event's own span."""


def event_span(event: Event) -> float:
    """A run length (s) that shows ``event`` whole and ``EVENT_TAIL`` after it (at least 0.5 s):
    the end of its ramp or pulse, for an emergency stop 0.6 s (the default machine stops in
    0.33 s), for a motor trip 1 s (the speed loops' reaction).

    >>> event_span(parse_event("start-up:ramp=2"))
    2.4
    """
    p = event.params
    t = float(p["time"])
    extra = {"impact": "duration", "jam": "ramp", "gripper-slip": "ramp", "start-up": "ramp"}.get(event.name)
    span = t + (float(p[extra]) if extra else {"emergency-stop": 0.6, "motor-trip": 1.0}[event.name])
    return max(0.5, round(span + EVENT_TAIL, 6))


def event_force(event: Event, dofs: tuple[str, ...], t: np.ndarray, mean_torque: float) -> np.ndarray:
    """The extra generalized force of an impact or a jam at times ``t`` (rows), N and N*m.

    Impact: a half sine ``-A sin(pi (t - t_e) / T)`` on ``body.direction`` for ``t_e <= t <= t_e + T``.
    Jam: the load torque rises linearly from the mean ``T_L`` to the breakaway torque over the ramp
    and stays there: ``-(T_b - T_L) min(1, (t - t_e) / ramp)`` on ``center.rz``.
    """
    out = np.zeros((len(t), len(dofs)))
    p = event.params
    t_e = float(p["time"])
    if event.name == "impact":
        T = float(p["duration"])
        s = (t - t_e) / T
        pulse = np.where((s >= 0) & (s <= 1), np.sin(np.pi * np.clip(s, 0, 1)), 0.0)
        out[:, dofs.index(dof_label(str(p["body"]), str(p["direction"])))] = -float(p["magnitude"]) * pulse
    elif event.name == "jam":
        extra = breakaway_torque(event, mean_torque) - mean_torque
        ramp = np.clip((t - t_e) / float(p["ramp"]), 0.0, 1.0)
        out[:, dofs.index(dof_label("center", "rz"))] = -extra * ramp
    return out


def breakaway_torque(event: Event, mean_torque: float) -> float:
    """A jam's breakaway torque (N*m): its parameter, else ``JAM_BREAKAWAY_FACTOR`` x the mean."""
    b = event.params.get("breakaway")
    return JAM_BREAKAWAY_FACTOR * mean_torque if b is None else float(b)


def tripped_motor(event: Event, dofs: tuple[str, ...]) -> int:
    """Matrix index of the motor a ``motor-trip`` stops."""
    return dofs.index(motor_dofs(dofs)[int(event.params["motor"]) - 1])
