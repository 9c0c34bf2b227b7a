"""A shipped protocol's dataset passes the IOOS compliance-checker, the field's standard CF
checker, for the CF version the dataset declares: no error, no warning, no check that crashed."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import xarray as xr

from hcvstr.cohort import run_protocol
from hcvstr.dataset import CONVENTIONS, read, upgrade_names, write_atomic
from hcvstr.protocol import load_protocol

# the detour protocol has every optional part: recorded sweeps (branch, sweep_step), a lesion
# from a later phase (lesion_active on area), a 4-move maze, and references
SHORT = {"subjects": 1, "episodes_scale": 0.05}


def _checker() -> str:
    """The ``compliance-checker`` script of this interpreter's environment (pip puts it there)."""
    pytest.importorskip("compliance_checker")
    script = Path(sys.executable).with_name("compliance-checker")
    if not script.exists():
        pytest.skip(f"no compliance-checker script beside {sys.executable}")
    return str(script)


def _failures(report: dict, priority: str) -> list[str]:
    """The messages of the checks of one priority that did not score full points."""
    return [f"{r['name']}: {msg}" for r in report[priority] if r["value"][0] < r["value"][1]
            for msg in (r["msgs"] or ["(no message)"])]


@pytest.fixture(scope="module")
def detour_file(tmp_path_factory) -> Path:
    protocol = load_protocol("tolman1930_detour").shortened(**SHORT)
    path = tmp_path_factory.mktemp("cf") / "detour.nc"
    write_atomic(run_protocol(protocol), path)
    return path


#: The detour protocol with a grid beside its groups: numeric and string axis coordinates,
#: NaN and "" on the hand-written groups' rows.
GRID = """
[[grids]]
name = "dose"
lesion_from = "block-A"
axes.lesion.hippocampus = [0.5, 1.0]
axes.lesion_from = ["block-A", "block-B"]
"""


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory) -> Path:
    from hcvstr.protocol import parse_protocol

    shipped = load_protocol("tolman1930_detour")
    protocol = parse_protocol(shipped.text + GRID, source="detour_grid.toml").shortened(**SHORT)
    path = tmp_path_factory.mktemp("cf") / "detour_grid.nc"
    write_atomic(run_protocol(protocol), path)
    return path


@pytest.mark.slow
@pytest.mark.parametrize("which", ["detour_file", "grid_file"])
def test_a_shipped_dataset_passes_the_cf_checker(which, request):
    detour_file = request.getfixturevalue(which)
    checker = _checker()
    assert CONVENTIONS.startswith("CF-")
    test = "cf:" + CONVENTIONS.removeprefix("CF-")          # the version the file declares
    done = subprocess.run([checker, "--test", test, "--format", "json", "-o", "-",
                           str(detour_file)], capture_output=True, text=True, timeout=300)
    report = json.loads(done.stdout)[test]
    errors = _failures(report, "high_priorities")
    warnings = _failures(report, "medium_priorities")
    assert not errors, "CF errors:\n" + "\n".join(errors)
    assert not warnings, "CF warnings:\n" + "\n".join(warnings)
    # exit status 2: a check raised (the checker could not judge part of the file)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    assert report["scored_points"] == report["possible_points"]


def test_the_file_says_what_cf_wants(detour_file):
    ds = read(detour_file)
    assert ds.attrs["Conventions"] == CONVENTIONS == "CF-1.11"
    assert "depth" not in ds.dims and ds["sweep_x"].dims[-1] == "sweep_step"
    assert ds["sweep_step"].values.tolist() == list(range(1, ds.sizes["sweep_step"] + 1))
    assert "area" not in ds.variables and ds["area_name"].dims == ("area",)
    assert ds["lesion_active"].sel(area_name="hippocampus").dims == ("subject", "episode")
    assert ds.attrs["references"].strip()    # present, as the protocol has references


def test_a_file_of_0_2_reads_with_the_new_names(detour_file, tmp_path):
    new = read(detour_file)
    # a 0.2.x file: the sweep dimension `depth`, the area names as coordinate variable `area`
    old = new.drop_indexes("area_name").rename_vars({"area_name": "area"})
    old = old.rename({"sweep_step": "depth"})
    old.attrs.update(Conventions="CF-1.8", hcvstr_version="0.2.0", references="")
    write_atomic(old, tmp_path / "old.nc")
    back = read(tmp_path / "old.nc")
    assert back["sweep_x"].dims == new["sweep_x"].dims
    for name in new.variables:
        assert back[name].dims == new[name].dims, name
        assert back[name].equals(new[name]), name
    with xr.open_dataset(tmp_path / "old.nc") as raw:   # the file really has the old names
        assert "depth" in raw.dims and raw["area"].dims == ("area",)
    xr.testing.assert_identical(upgrade_names(new), new)    # a new dataset: unchanged
