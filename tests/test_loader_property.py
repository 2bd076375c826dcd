"""Property test of the machine-file loader (issue 13): random values and units in random keys.

Whatever a machine file holds, the loader returns a machine or raises one
:class:`~tbmdyn.errors.InputError` of one line, quickly; the command line then exits 0 or 2 with
one line, never anything else. Derandomized (the same examples on every run, no example database),
so CI is reproducible; 2,000 files in-process, a sample of 60 more through the command line.
"""

import json
import math
import time

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from tbmdyn.cli import app
from tbmdyn.errors import InputError
from tbmdyn.machine.loader import load_machine, parameter_paths

PATHS = parameter_paths()
UNITS = ["kg", "t", "g", "m", "mm", "km", "N/m", "N*m/rad", "kg*m^2", "kg m**2", "Pa", "MPa", "s", "ms", "W", "kW",
         "N", "kN", "rpm", "deg", "rad", "Hz", "m/h", "1/s", "furlong", "degC", "%", "", "**", "kg**10**10",
         "m^99", "(kg", "kg)", "1/0", "__import__('os')", "kg kg", "N/(mm*um)", "µm", "°"]
NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**30), 10**30),
                    st.sampled_from([0, 1, -1, 1e308, 1e-300, 5e-324, 2**63, 2**64, 10**400]))
SETTINGS = settings(derandomize=True, database=None, deadline=None, print_blob=True,
                    suppress_health_check=list(HealthCheck))


def number_text(x) -> str:
    return repr(x) if isinstance(x, float) else str(x)


UNIT_STRINGS = st.builds(lambda x, sep, u: f"{number_text(x)}{sep}{u}", NUMBERS, st.sampled_from([" ", "", "  "]),
                         st.sampled_from(UNITS))
SCALARS = st.one_of(NUMBERS, UNIT_STRINGS, st.booleans(), st.text(max_size=30),
                    st.sampled_from(["auto", "default", "series", "rayleigh", "rest", "external", "10**10**10 kg",
                                     "1/0 kg", "5.6 rpm", "26 deg", "[/bold]"]))
VALUES = st.one_of(SCALARS, st.lists(SCALARS, max_size=10), st.dictionaries(st.sampled_from(["name", "top", "ucs"]),
                                                                           SCALARS, max_size=3))
KEYS = st.one_of(st.sampled_from(PATHS), st.sampled_from(PATHS).map(lambda p: p + "x"),
                 st.from_regex(r"[a-z_]{1,8}(\.[a-z_]{1,8}){0,2}", fullmatch=True))


def toml_scalar(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return ("nan" if math.isnan(v) else "inf" if v > 0 else "-inf") if not math.isfinite(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_scalar(x) for x in v) + "]"
    return "{" + ", ".join(f"{k} = {toml_scalar(x)}" for k, x in v.items()) + "}"


FILES = st.one_of(
    st.lists(st.tuples(KEYS, VALUES), min_size=1, max_size=6).map(
        lambda kv: "".join(f"{k} = {toml_scalar(v)}\n" for k, v in kv)),
    st.binary(max_size=200).map(lambda b: b.decode("latin-1")),
)


def check_load(tmp_path, text: str):
    path = tmp_path / "m.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    t0 = time.process_time()  # CPU time: a hanging evaluation burns it; other processes' load does not
    try:
        load_machine(path)
    except InputError as exc:
        assert "\n" not in exc.message, exc.message
        assert len(exc.message) < 2000
    assert time.process_time() - t0 < 5, text
    return path


@settings(SETTINGS, max_examples=2000)
@given(text=FILES)
def test_loader_returns_a_machine_or_one_input_error(tmp_path_factory, text):
    check_load(tmp_path_factory.getbasetemp(), text)

runner = CliRunner()


@settings(SETTINGS, max_examples=60)
@given(text=FILES)
def test_cli_exits_0_or_2_with_one_line(tmp_path_factory, text):
    path = check_load(tmp_path_factory.getbasetemp(), text)
    res = runner.invoke(app, ["params", "--json", "-c", str(path)])
    assert res.exit_code in (0, 2), (res.exit_code, res.output, text)
    if res.exit_code == 2:
        err = res.stderr.strip()
        assert err.startswith("tbmdyn: error: ") and "\n" not in err, err
    else:
        json.loads(res.stdout)
