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


def test_a_cached_modes_file_with_damaged_arrays_is_computed_again(tmp_path, monkeypatch):
    """A run's cache whose provenance is current but whose arrays are damaged was an
    exit-2 error after the readers' checks (issue 18); it is a cache the user did not
    name, so it is computed again, saying why, as a missing or stale one is."""
    import dataclasses
    import json

    import h5py

    import housing.pipeline
    from coupling.housing_source import ensure_modes
    from housing.modes_file import write_modes
    from housing.request import request_provenance
    from tests.test_reader_faults import block_modes

    request = modes_request(load_scene("grinder"), tmp_path, n_modes=8, mesh_size=0.012)
    cache = tmp_path / "housing-modes.h5"
    fresh = dataclasses.replace(block_modes(), provenance=json.loads(json.dumps(
        request_provenance(request), sort_keys=True)))
    write_modes(cache, fresh)
    with h5py.File(cache, "r+") as f:
        del f["frequencies_hz"]
        f["frequencies_hz"] = "damaged"
    said = []
    monkeypatch.setattr(housing.pipeline, "compute_modes", lambda req, progress=None:
                        (fresh, None))
    data, _ = ensure_modes(request, cache, say=said.append)
    assert said and "it is damaged" in said[0] and str(cache) in said[0]
    assert data.n_modes == fresh.n_modes
