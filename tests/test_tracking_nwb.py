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
