"""The package's face: ``import tbmdyn`` exposes the public API, each name documented, cheaply."""

from __future__ import annotations

import inspect
import subprocess
import sys

import pytest

import tbmdyn

FACE = [n for n in tbmdyn.__all__ if n != "__version__"]


def public_members(cls: type) -> list[tuple[str, object]]:
    return [(name, member) for name, member in vars(cls).items()
            if not name.startswith("_") and (inspect.isfunction(member) or isinstance(member, property))]


@pytest.mark.parametrize("name", FACE)
def test_every_public_name_has_a_docstring(name):
    obj = getattr(tbmdyn, name)
    doc = inspect.getdoc(obj) or ""
    assert doc.strip(), f"tbmdyn.{name} has no docstring"
    if inspect.isfunction(obj):  # numpydoc: what goes in, what comes out, an example that runs
        for section in ("Parameters", "Returns", "Examples"):
            assert f"{section}\n---" in doc, f"tbmdyn.{name}: no {section} section"
    if inspect.isclass(obj):
        undocumented = [m for m, member in public_members(obj)
                        if not (inspect.getdoc(member.fget if isinstance(member, property) else member) or "")]
        assert not undocumented, f"tbmdyn.{name}: methods without a docstring: {undocumented}"


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'simlate'"):
        tbmdyn.simlate  # noqa: B018


def test_import_tbmdyn_loads_no_analysis_until_used():
    code = ("import sys, tbmdyn; heavy = [m for m in ('tbmdyn.api', 'numba', 'pandas', 'xarray') if m in sys.modules];"
            "print(heavy); tbmdyn.load_machine; print('tbmdyn.machine.loader' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["[]", "True"], out


def test_python_m_tbmdyn_and_version():
    proc = subprocess.run([sys.executable, "-m", "tbmdyn", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == f"tbmdyn {tbmdyn.__version__}", proc
    proc = subprocess.run([sys.executable, "-m", "tbmdyn", "modal", "--json", "-n", "1"], capture_output=True,
                          text=True)
    assert proc.returncode == 0 and '"frequencies_hz"' in proc.stdout, proc.stderr
