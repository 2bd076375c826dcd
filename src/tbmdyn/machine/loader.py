"""Reading a machine: TOML file (or the built-in default) plus ``--set PATH=VALUE`` overrides.

All failures raise :class:`tbmdyn.errors.InputError` with one line naming the file (or
``--set``), the key and the reason.
"""

from __future__ import annotations

import difflib
import re
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from tbmdyn.errors import InputError
from tbmdyn.files import read_input_text
from tbmdyn.machine.schema import Machine

BUILTIN = "<built-in machine>"
OVERRIDES = "overrides"
"""What an error in an override names (the ``overrides`` parameter; the CLI shows ``--set``)."""


def load_machine(path: str | Path | None = None, overrides: Sequence[str] = ()) -> Machine:
    """Return the validated machine of ``path`` (``None``: the built-in default) with overrides.

    Parameters
    ----------
    path : str or Path, optional
        A machine TOML file; ``None`` is the built-in machine of the paper.
    overrides : sequence of str
        ``"section.key=value"`` strings; the value is read as a TOML value (``8.9e7``, ``[1, 2]``,
        ``"4 rpm"``) and, if that fails, as a plain string.

    Returns
    -------
    Machine
        The validated machine, SI values inside.

    Raises
    ------
    InputError
        One line naming the file (or ``--set``), the key and the reason.

    Examples
    --------
    >>> from tbmdyn import load_machine
    >>> load_machine(overrides=["operation.speed_rpm=4"]).operation.speed_rpm
    4.0
    """
    source = str(path) if path is not None else BUILTIN
    data = read_toml(path) if path is not None else {}
    set_paths = apply_overrides(data, overrides)
    machine = validate_machine(data, source=source, set_paths=set_paths)
    if path is not None:
        _resolve_relative_paths(machine, Path(path).parent, set_paths)
    return machine


def machine_data(machine: Machine) -> dict[str, Any]:
    """The machine as plain data (SI values) that re-validates to the same machine."""
    return machine.model_dump(mode="python")


def apply_overrides(data: dict[str, Any], overrides: Sequence[str], *, source: str = OVERRIDES) -> list[str]:
    """Set each ``PATH=VALUE`` of ``overrides`` in the machine data ``data`` (changed in place).

    A missing or absent (``None``) table on the way is created; a path through a value that is
    not a table is an :class:`InputError` naming ``source``. Returns the paths set, in order.
    """
    paths = []
    for text in overrides:
        key, value = parse_override(text, source=source)
        parts = key.split(".")
        node = data
        for i, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:  # not given, or an optional section that is absent (ring.bearing_rollers)
                child = node[part] = {}
            if not isinstance(child, dict):
                raise InputError(f"{'.'.join(parts[: i + 1])} is not a table", source=source, key=key)
            node = child
        node[parts[-1]] = value
        paths.append(key)
    return paths


def validate_machine(data: dict[str, Any], *, source: str = BUILTIN, set_paths: Sequence[str] = (),
                     set_source: str = OVERRIDES) -> Machine:
    """Validate machine data; a failure is an :class:`InputError` that names ``source``, or
    ``set_source`` when the offending key is one of ``set_paths`` (the overrides)."""
    try:
        return Machine.model_validate(data)
    except ValidationError as exc:
        raise _as_input_error(exc, source, set_paths, set_source) from None
    except InputError as exc:
        raise InputError(exc.reason, source=exc.source or source, key=exc.key) from None


def parameter_paths() -> list[str]:
    """Every parameter path of the machine file (sections and keys, ``drive.motor_inertia``)."""
    out: list[str] = []

    def walk(model: type[BaseModel], prefix: str) -> None:
        for key, fld in model.model_fields.items():
            path = f"{prefix}{key}"
            out.append(path)
            sub = _model_of(fld.annotation)
            if sub is not None:
                walk(sub, path + ".")

    walk(Machine, "")
    return out


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; unreadable or malformed files raise :class:`InputError`."""
    p = Path(path)
    text = read_input_text(p, "machine TOML file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({' '.join(str(exc).split())})", source=str(p)) from None
    except RecursionError:
        raise InputError("not valid TOML (nested too deeply)", source=str(p)) from None


def parse_value(raw: str) -> Any:
    """Read a value as TOML (``8.9e7``, ``[1, 2]``, ``"4 rpm"``, ``true``), else as a plain string."""
    raw = raw.strip()
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def parse_override(text: str, *, source: str = OVERRIDES) -> tuple[str, Any]:
    """Split ``PATH=VALUE`` and read VALUE with :func:`parse_value`."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise InputError(f"expected PATH=VALUE, got {text!r}", source=source)
    return key, parse_value(raw)


def _field_names_at(loc: Sequence[str | int]) -> list[str]:
    """Field names of the schema section at ``loc`` (for did-you-mean suggestions)."""
    model: type[BaseModel] | None = Machine
    for part in loc:
        if model is None or isinstance(part, int):
            continue
        field = model.model_fields.get(str(part))
        if field is None:
            return []
        model = _model_of(field.annotation)
    return list(model.model_fields) if model is not None else []


def _model_of(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _model_of(arg)
        if found is not None:
            return found
    return None


def _dotted(loc: Sequence[str | int]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _sets_a_named_key(section: str, message: str, set_paths: Sequence[str]) -> bool:
    """True when an override sets a key of ``section`` that ``message`` names."""
    words = set(re.findall(r"[A-Za-z_]\w*", message))
    return any(p.startswith(section + ".") and re.split(r"[.\[]", p[len(section) + 1:])[0] in words
               for p in set_paths)


def _as_input_error(exc: ValidationError, source: str, set_paths: Sequence[str], set_source: str) -> InputError:
    err = exc.errors()[0]
    loc = [p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function-"))]
    msg = str(err["msg"]).removeprefix("Value error, ")
    kind = err["type"]
    if kind == "extra_forbidden":
        names = _field_names_at(loc[:-1])
        close = difflib.get_close_matches(str(loc[-1]), names, n=1, cutoff=0.5)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        msg = f"unknown key{hint}"
    elif kind == "value_error" and ":" in msg:
        head, _, rest = msg.partition(":")
        if head.strip() in _field_names_at(loc):
            # a section's check relating several of its keys: blame --set when it set a key named here
            if _sets_a_named_key(_dotted(loc), msg, set_paths):
                set_paths = [*set_paths, _dotted(loc)]
            loc = [*loc, head.strip()]
            msg = rest.strip()
    elif "input" in err and kind not in ("missing",):
        got = repr(err["input"])
        msg = f"{msg} (got {got if len(got) <= 80 else got[:77] + '...'})"
    key = _dotted(loc)
    from_set = (source == BUILTIN and bool(set_paths)) or any(
        key == p or key.startswith((p + ".", p + "[")) or (kind == "extra_forbidden" and p.startswith(key + "."))
        for p in set_paths)
    where = set_source if from_set else source
    return InputError(msg, source=where, key=key or None)


def _resolve_relative_paths(machine: Machine, base: Path, set_paths: Sequence[str] = ()) -> None:
    """Make the file names a machine file gives relative to that file (``--set`` ones stay as given:
    relative to the working directory)."""

    def from_file(key: str) -> bool:
        return not any(key == p or key.startswith(p + ".") for p in set_paths)

    cutters = machine.loads.cutters
    if from_file("loads.cutters.layout") and cutters.layout != "default" and not Path(cutters.layout).is_absolute():
        cutters.layout = str(base / cutters.layout)
    series = machine.loads.series_file
    if from_file("loads.series_file") and series and not Path(series).is_absolute():
        machine.loads.series_file = str(base / series)
