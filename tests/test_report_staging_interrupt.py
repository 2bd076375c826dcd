"""An interrupt right after the report's staging folder is made removes the folder.

CI failure (stop 24): ``test_kill_report_at_a_random_instant[SIGKILL]`` sends SIGINT to a report
as soon as its staging folder appears; the folder was made before the ``try`` that removes it, so
an interrupt during the imports and the page's set-up in between left ``.rep.<pid>.*.partial``.
Both windows are hit here on purpose, deterministically.
"""

from __future__ import annotations

import pytest

import tbmdyn.report.html as html
import tbmdyn.report.staging as staging
from tbmdyn.report import write_report


def leftovers(parent):
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


def test_an_interrupt_while_the_page_is_set_up_leaves_no_staging_folder(tmp_path, monkeypatch):
    made: list[str] = []
    real_staging_dir = staging.staging_dir

    def recording_staging_dir(target):
        folder = real_staging_dir(target)
        made.append(folder.name)
        return folder

    def interrupted_page(*args, **kwargs):
        raise KeyboardInterrupt

    import tbmdyn.report.build as build

    monkeypatch.setattr(build, "staging_dir", recording_staging_dir)
    monkeypatch.setattr(html, "Page", interrupted_page)
    with pytest.raises(KeyboardInterrupt):
        write_report(None, tmp_path / "rep", duration=0.2)
    assert len(made) == 1  # the folder was made, then the interrupt came
    assert leftovers(tmp_path) == []
    assert not (tmp_path / "rep").exists()


def test_an_interrupt_inside_staging_dir_after_the_mkdir_leaves_no_folder(tmp_path, monkeypatch):
    def interrupted_chmod(path, mode):
        raise KeyboardInterrupt

    monkeypatch.setattr(staging.os, "chmod", interrupted_chmod)
    with pytest.raises(KeyboardInterrupt):
        staging.staging_dir(tmp_path / "rep")
    assert leftovers(tmp_path) == []


def test_an_interrupt_while_an_output_file_is_prepared_leaves_no_temporary_file(tmp_path, monkeypatch):
    import tbmdyn.files as files

    def interrupted_chmod(path, mode):
        raise KeyboardInterrupt

    monkeypatch.setattr(files.os, "chmod", interrupted_chmod)
    with pytest.raises(KeyboardInterrupt), files.atomic_path(tmp_path / "out.nc"):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == []
