"""Every public name has a numpydoc docstring, and the README's Python examples run as written.

Public: every name of ``tbmdyn.__all__`` (the package face, ``_EXPORTS``) and the public
methods and properties of its classes. A public function or class needs a docstring with an
``Examples`` section (numpydoc's heading, underlined); a method or property a docstring. The
examples themselves run as doctests in the suite.
"""

import inspect
import re
from pathlib import Path

import pytest

import tbmdyn

ROOT = Path(__file__).resolve().parents[1]
FACE = sorted(n for n in tbmdyn.__all__ if not n.startswith("__"))
EXAMPLES = re.compile(r"^Examples\n-{8}$", re.MULTILINE)


def members(cls):
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(member, property):
            yield name, member.fget
        elif isinstance(member, staticmethod | classmethod):
            yield name, member.__func__
        elif hasattr(member, "func") and callable(member.func):  # functools.cached_property
            yield name, member.func
        elif inspect.isfunction(member):
            yield name, member


@pytest.mark.parametrize("name", FACE)
def test_public_name_has_a_numpydoc_docstring_with_examples(name):
    obj = getattr(tbmdyn, name)
    doc = inspect.getdoc(obj) or ""
    assert doc.strip(), f"tbmdyn.{name} has no docstring"
    assert EXAMPLES.search(doc), f"tbmdyn.{name}: no numpydoc 'Examples' section"


@pytest.mark.parametrize("name", [n for n in FACE if inspect.isclass(getattr(tbmdyn, n))])
def test_public_methods_have_docstrings(name):
    cls = getattr(tbmdyn, name)
    bare = [m for m, f in members(cls) if not (f.__doc__ or "").strip()]
    assert not bare, f"{name}: public members without a docstring: {bare}"


def test_the_check_can_fail():
    class Bare:
        def visible(self):
            return 1

    assert [m for m, f in members(Bare) if not (f.__doc__ or "").strip()] == ["visible"]
    assert not EXAMPLES.search("Examples\n---")  # a short underline is not the section


def readme_blocks() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.MULTILINE | re.DOTALL)


def test_readme_has_python_examples():
    assert len(readme_blocks()) >= 2


@pytest.mark.parametrize("index", range(len(readme_blocks())))
def test_readme_python_block_runs_as_written(index, tmp_path, monkeypatch):
    """Each block in a fresh namespace, in an empty working directory (the files it writes)."""
    # no matplotlib.use(...): the blocks draw with tbmdyn's figures (no pyplot), and a backend set
    # here stays set for the rest of this worker's tests (it changed the layout of a figure
    # unpickled afterwards: test_report_forked failed after this test in loop run 2)
    monkeypatch.chdir(tmp_path)
    exec(compile(readme_blocks()[index], f"README.md block {index + 1}", "exec"), {"__name__": "readme"})
