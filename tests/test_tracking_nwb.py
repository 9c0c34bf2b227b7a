"""NWB sessions: import through pynwb (the optional extra ``nwb``), and h5py beside netCDF4."""

import subprocess
import sys

import numpy as np
import pytest

pynwb = pytest.importorskip("pynwb")

from hcvstr.analysis.measures import trial_table  # noqa: E402
from hcvstr.analysis.synthetic_lab import make_lab_sessions  # noqa: E402
from hcvstr.analysis.tracking import import_sessions  # noqa: E402


def test_nwb_sessions_give_the_trials_of_the_csv_ones(tmp_path):
    csv_path, _ = make_lab_sessions(tmp_path / "csv", n_per_group=1, n_trials=10, seed=2)
    nwb_path, _ = make_lab_sessions(tmp_path / "nwb", n_per_group=1, n_trials=10, seed=2,
                                    fmt="nwb")
    a = trial_table(import_sessions(csv_path))
    ds = import_sessions(nwb_path)
    b = trial_table(ds)
    for col in ("goal", "choice", "correct", "phase", "trial_type", "vte_behav"):
        assert a[col].tolist() == b[col].tolist(), col
    # the CSV rounds positions to 1e-4 cm and times to 1e-6 s (so its Δt is 0.033333 s), NWB
    # keeps them: the same windows and boxcar, IdPhi within 1 % (a window choice may flip)
    assert np.allclose(a["idphi"], b["idphi"], rtol=1e-2, atol=1e-2)
    kinds = {f["kind"] for f in __import__("json").loads(ds.attrs["source_files"])}
    assert kinds == {"nwb"}
    # without subject, group and lesion in the session file, the NWB files name them
    text = nwb_path.read_text(encoding="utf-8")
    bare = "\n".join(line for line in text.splitlines()
                     if not line.startswith(("subject =", "group =", "lesion =")))
    nwb_path.write_text(bare + "\n", encoding="utf-8")
    back = import_sessions(nwb_path)
    for name in ("subject_id", "group", "lesion"):
        assert back[name].values.tolist() == ds[name].values.tolist(), name


_ORDER = """
import sys
for m in sys.argv[1].split(","):
    __import__(m)
import numpy as np, pynwb, xarray as xr
with pynwb.NWBHDF5IO(sys.argv[2], "r") as io:
    nwb = io.read()
    x = np.asarray(nwb.processing["behavior"]["Position"]["head"].data[:, 0])
xr.Dataset({"x": ("s", x)}).to_netcdf(sys.argv[3], engine="netcdf4")
with xr.open_dataset(sys.argv[3], engine="netcdf4") as back:
    assert np.allclose(back["x"].values, x)
print("ok", len(x))
"""


@pytest.mark.slow
def test_h5py_and_netcdf4_in_one_process_in_either_import_order(tmp_path):
    # both bundle an HDF5 library; some builds fail with "NetCDF: HDF error" depending on which
    # is imported first (Unidata/netcdf4-python#694): read NWB and write netCDF in one process,
    # each order in a process of its own (the two run side by side), importing no more than
    # pynwb and xarray need; the importer itself runs in this process, beside the netCDF files
    # the other tests write
    path, _ = make_lab_sessions(tmp_path, n_per_group=1, n_trials=2, seed=1, fmt="nwb")
    nwb = sorted(path.parent.glob("*.nwb"))[0]
    runs = {order: subprocess.Popen([sys.executable, "-c", _ORDER, order, str(nwb),
                                     str(tmp_path / f"{order}.nc")], stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
            for order in ("h5py,netCDF4", "netCDF4,h5py")}
    for order, proc in runs.items():
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0 and out.startswith("ok"), f"{order}: {err}"


def _zones_in_metres(raw):
    """The session file's zones (cm) in metres, with units = "m"."""
    z = raw["zones"]
    m = {k: [[v / 100.0 for v in pt] for pt in z[k]] for k in ("arena", "choice_point")}
    m["arms"] = {k: [[v / 100.0 for v in pt] for pt in poly] for k, poly in z["arms"].items()}
    return {**raw, "tracking": {**raw["tracking"], "units": "m"}, "zones": m}


def test_nwb_zones_in_metres_with_units_m(tmp_path):
    # an NWB file states its positions' unit itself (read into cm); for NWB, [tracking] units
    # is the zones' unit: the same zones in metres with units = "m" give the same import
    import tomllib
    from hcvstr.analysis.tracking import load_session_file

    from hcvstr import ConfigError

    path, _ = make_lab_sessions(tmp_path, n_per_group=1, n_trials=6, seed=3, fmt="nwb")
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    a = import_sessions(raw, base=tmp_path)
    b = import_sessions(_zones_in_metres(raw), base=tmp_path)
    assert np.isfinite(a["idphi_tracked"].values).sum() == 12
    for name in ("choice", "goal", "track_in_zone", "track_arm"):
        assert a[name].values.tolist() == b[name].values.tolist(), name
    for name in ("cp_enter", "cp_exit", "idphi_tracked"):
        assert np.array_equal(a[name].values, b[name].values, equal_nan=True), name
    px = {**raw, "tracking": {**raw["tracking"], "units": "px", "px_per_cm": 4.0}}
    with pytest.raises(ConfigError, match=r"tracking\.units: an NWB SpatialSeries is in "
                                          r"metres or cm, never pixels") as err:
        load_session_file(px, base=tmp_path)
    assert "\n" not in str(err.value)


_IMPORT = """
import sys
__import__(sys.argv[1])
from hcvstr.cli import main
sys.exit(main(["import", sys.argv[2], "-o", sys.argv[3]]))
"""


@pytest.mark.slow
def test_hcvstr_import_reads_nwb_and_writes_netcdf_after_either_library(tmp_path):
    # the importer's own process: NWB read through pynwb/h5py, the dataset written by netCDF4,
    # with netCDF4 imported first, or h5py (each in a process of its own, side by side)
    import xarray as xr

    path, _ = make_lab_sessions(tmp_path, n_per_group=1, n_trials=3, seed=1, fmt="nwb")
    runs = {first: subprocess.Popen([sys.executable, "-c", _IMPORT, first, str(path),
                                     str(tmp_path / f"{first}.nc")], stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
            for first in ("netCDF4", "h5py")}
    for first, proc in runs.items():
        _, err = proc.communicate(timeout=180)
        assert proc.returncode == 0, f"{first} first: {err}"
        with xr.open_dataset(tmp_path / f"{first}.nc", engine="netcdf4") as ds:
            assert ds.attrs["source"] == "tracking" and ds.sizes["subject"] == 2
