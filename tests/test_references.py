"""References in the product files must resolve inside the repository.

Users get the repository, nothing beside it. So the product files (sources, README, docs,
benchmarks, build files) must not point at

(a) files users do not have: the specification and interface notes kept outside the repository
    (the upper-case specification and interface files, anything under the parent's shared
    folder, their section references and provenance tags; the patterns are spelled in pieces
    below so that this file does not itself match them);
(b) repository paths that do not exist (``docs/...``, ``benchmarks/...``, ``tests/...``, ``src/...``,
    ``examples/...`` with a file extension);
(c) sections of ``docs/model.md`` that it does not have: ``docs/model.md §N`` and the provenance tag
    ``[model §N]`` need a heading ``## N.`` there (``§N.M`` is satisfied by the heading of N).

The checker is :func:`check_text`; :func:`test_checker_reports_bad_references` shows it can fail.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODEL_DOC = "docs/model.md"
SPEC, IFACE, SHARED = "MO" "DEL", "INTER" "FACE", "/sha" "red"  # in pieces: this file must not match itself

PRODUCT_GLOBS = ("src/**/*.py", "README.md", "docs/**/*.md", "benchmarks/**/*.py", "pyproject.toml", "Makefile")
"""The files users read or run (tests/ itself is not a product file)."""
EXCLUDED_PARTS = (".venv", "__pycache__", "tests")

# (a) files outside the repository; case-sensitive, so ``docs/model.md`` is not the spec file
OUTSIDE_PATTERNS = (
    (SPEC + ".md", re.compile(SPEC + r"\.md")),
    (IFACE + ".md", re.compile(IFACE + r"\.md")),
    (".." + SHARED, re.compile(r"\.\." + SHARED)),
    (SPEC + " §", re.compile(SPEC + r"\s*§")),
    ("[" + SPEC, re.compile(r"\[" + SPEC)),
)

# (b) a repository-relative path: a known top folder, a slash, and a file name with an extension
REPO_PATH = re.compile(r"(?<![\w./-])((?:docs|benchmarks|tests|src|examples)/[\w./-]*\.[A-Za-z0-9]+)")

# (c) section references into docs/model.md: "docs/model.md §4", "docs/model.md §1, §2",
# "docs/model.md §3-§6", and the provenance tag "[model §4.2 ...]"
_SECTIONS = r"((?:\s*(?:,|and|-|–|to)?\s*§\s*\d+(?:\.\d+)*)+)"
MODEL_DOC_REF = re.compile(r"docs/model\.md" + _SECTIONS)
MODEL_TAG_REF = re.compile(r"\[model" + _SECTIONS)
SECTION_NUMBER = re.compile(r"§\s*(\d+)")
HEADING = re.compile(r"^## (\d+)\.", re.MULTILINE)


def product_files(root: Path = ROOT) -> list[Path]:
    """The product files under ``root`` (sorted, unique)."""
    found: set[Path] = set()
    for pattern in PRODUCT_GLOBS:
        for path in root.glob(pattern):
            rel = path.relative_to(root)
            if not path.is_file():
                continue
            if any(part in EXCLUDED_PARTS or part.endswith(".egg-info") for part in rel.parts):
                continue
            found.add(path)
    return sorted(found)


def model_sections(root: Path = ROOT) -> set[str]:
    """Section numbers N that have a heading ``## N.`` in docs/model.md (empty if it is missing)."""
    doc = root / MODEL_DOC
    if not doc.is_file():
        return set()
    return set(HEADING.findall(doc.read_text(encoding="utf-8")))


def check_text(text: str, source: str, *, root: Path = ROOT, sections: Iterable[str] | None = None) -> list[str]:
    """Every unresolved reference of ``text`` as ``"source:line: what: the line"``.

    ``root`` is where repository paths must exist; ``sections`` the section numbers of docs/model.md
    (default: read from ``root``).
    """
    have = set(model_sections(root) if sections is None else sections)
    problems: list[str] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        where = f"{source}:{lineno}"
        shown = line.strip()
        if len(shown) > 160:
            shown = shown[:157] + "..."
        outside = [name for name, pattern in OUTSIDE_PATTERNS if pattern.search(line)]
        if outside:
            problems.append(f"{where}: refers to a file users do not have ({', '.join(outside)}): {shown}")
        for path in dict.fromkeys(REPO_PATH.findall(line)):
            if not (root / path).exists():
                problems.append(f"{where}: no such file in the repository ({path}): {shown}")
        for pattern, what in ((MODEL_DOC_REF, "docs/model.md"), (MODEL_TAG_REF, "[model")):
            for group in pattern.findall(line):
                for number in dict.fromkeys(SECTION_NUMBER.findall(group)):
                    if number not in have:
                        problems.append(f"{where}: {what} §{number} has no heading '## {number}.' in "
                                        f"{MODEL_DOC}: {shown}")
    return problems


def check_files(paths: Iterable[Path], root: Path = ROOT) -> list[str]:
    sections = model_sections(root)
    problems: list[str] = []
    for path in paths:
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        problems += check_text(text, str(path.relative_to(root)), root=root, sections=sections)
    return problems


def _report(problems: list[str]) -> str:
    return f"{len(problems)} unresolved reference(s):\n" + "\n".join(problems)


def test_model_and_formats_docs_resolve():
    """docs/model.md and docs/formats.md resolve on their own, and docs/model.md has §1-§12
    (every product file, these included, is checked by the next test)."""
    docs = [ROOT / MODEL_DOC, ROOT / "docs" / "formats.md"]
    missing = [str(p.relative_to(ROOT)) for p in docs if not p.is_file()]
    assert not missing, f"missing: {', '.join(missing)}"
    assert model_sections() >= {str(n) for n in range(1, 13)}, f"{MODEL_DOC} lacks some of the headings ## 1. .. ## 12."
    problems = check_files(docs)
    assert not problems, _report(problems)


def test_product_references_resolve():
    """No product file points outside the repository, at a missing file or at a missing section."""
    files = product_files()
    assert any(p.suffix == ".py" for p in files), "no product files found"
    problems = check_files(files)
    assert not problems, _report(problems)


def test_checker_reports_bad_references(tmp_path):
    """The checker can fail: each kind of bad reference in a synthetic text is reported."""
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "model.md").write_text("# model\n\n## 4. Gear mesh\n\n## 8. Loads\n", encoding="utf-8")
    text = "\n".join([
        "good: docs/model.md §4 and docs/model.md §8.2, tag [model §4.1 mean].",  # 1
        f"bad: see {SPEC}.md §4",                                                   # 2
        f"bad: the spec in ..{SHARED}/",                                            # 3
        f"bad: a tag [{SPEC} §9]",                                                  # 4
        "bad: docs/missing.md and tests/nowhere/test_x.py.",                      # 5
        "bad: docs/model.md §5, tag [model §12.3], list docs/model.md §4, §7",    # 6
        "good: a path docs/model.md, a glob src/*.py, a URL https://x.org/src/a.py",  # 7
    ])
    problems = check_text(text, "synthetic.txt", root=tmp_path)
    by_line: dict[int, list[str]] = {}
    for p in problems:
        by_line.setdefault(int(p.split(":")[1]), []).append(p)
    assert set(by_line) == {2, 3, 4, 5, 6}, _report(problems)
    assert f"{SPEC}.md" in by_line[2][0]
    assert ".." + SHARED in by_line[3][0]
    assert SPEC + " §" in by_line[4][0] and "[" + SPEC in by_line[4][0]
    assert any("docs/missing.md" in p for p in by_line[5])
    assert any("tests/nowhere/test_x.py" in p for p in by_line[5])
    assert sorted(re.search(r"§(\d+)", p.split(": ", 1)[1]).group(1) for p in by_line[6]) == ["12", "5", "7"]
    assert all(p.startswith("synthetic.txt:") for p in problems)
