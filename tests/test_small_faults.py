"""Issue 18's smaller faults, one regression test each (the readers' faults are in
tests/test_reader_faults.py, the size limits in tests/test_run_limits.py)."""
from __future__ import annotations

import pytest

from coupling.cli.main import main
from coupling.housing_source import modes_request, recompute_reason
from coupling.scene.load import load_scene


@pytest.mark.parametrize("command", [["run", "gear-pair"], ["study", "response", "gear-pair"],
                                     ["modes", "grinder"], ["bench"]])
def test_an_empty_output_name_is_refused(command, capsys, tmp_path, monkeypatch):
    """`-o ""` wrote into the repository's results/ (the default) instead of being
    refused: now exit 2 naming the option, and nothing is written."""
    monkeypatch.chdir(tmp_path)
    assert main([*command, "-o", ""]) == 2
    assert "-o/--output: expected a folder or file name" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_forced_modes_run_without_a_file_says_there_is_none(tmp_path):
    """`gears modes` said "asked to recompute" when there was no modes file at all."""
    request = modes_request(load_scene("grinder"), tmp_path, n_modes=8, mesh_size=0.012)
    missing = tmp_path / "modes.h5"
    assert recompute_reason(missing, request, force=True) == "there is no modes file yet"
    assert recompute_reason(missing, request, force=False) == "there is no modes file yet"
