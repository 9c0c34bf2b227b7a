"""Datasets say what they hold: lesion per subject, CF units, provenance attributes; the in-memory
run_protocol and history_dataset give the same contract as the file."""

import numpy as np
import xarray as xr

from hcvstr import Rat
from hcvstr.cohort import run_cohort, run_protocol
from hcvstr.dataset import VARIABLES, history_dataset, lesion_label, read
from hcvstr.protocol import load_protocol
from hcvstr.rat import Lesion

VOLATILE = ("created", "history")


def _stable(ds: xr.Dataset) -> xr.Dataset:
    return ds.assign_attrs({k: "" for k in VOLATILE})


def test_run_protocol_equals_the_written_file(tmp_path, mini):
    protocol = load_protocol(mini)
    out = run_cohort(protocol, tmp_path / "mini.nc", progress=False)
    in_memory = run_protocol(protocol)
    xr.testing.assert_identical(_stable(read(out)), _stable(in_memory))
    assert (in_memory["steps"].values == read(out)["steps"].values).all()


def test_lesion_units_and_provenance(tmp_path, mini):
    ds = read(run_cohort(load_protocol(mini), tmp_path / "mini.nc", progress=False))
    assert list(ds["lesion"].values) == ["none", "none", "hippocampus=1.0", "hippocampus=1.0"]
    assert "lesion" in ds.coords
    for name, v in ds.variables.items():
        if v.dtype.kind in "OUS":
            assert "units" not in v.attrs, name        # CF: no units on strings
        else:
            assert v.attrs.get("units") == "1", (name, v.attrs.get("units"))
        assert v.attrs.get("long_name"), name
    for attr in ("source", "history"):
        assert attr in ds.attrs, attr
    assert "references" not in ds.attrs       # the protocol has none: CF, no empty attribute
    assert ds.attrs["Conventions"] == "CF-1.11"
    history = ds.attrs["history"]
    assert history.startswith(ds.attrs["created"]) and "mini.toml" in history
    assert "hcvstr" in ds.attrs["source"]


def test_lesion_label():
    assert lesion_label(Lesion()) == "none"
    assert lesion_label(Lesion(hippocampus=0.5, ventral_striatum=True)) == \
        "hippocampus=0.5, ventral_striatum"


def test_shipped_references_reach_the_dataset():
    p = load_protocol("tmaze_reversal").shortened(subjects=1, episodes_scale=0.05)
    ds = run_protocol(p)
    assert ds.attrs["references"].splitlines() == list(p.references)
    assert "Huang" in ds.attrs["references"]


def test_history_dataset_has_the_datasets_names_and_labels(mini):
    p = load_protocol(mini)
    rat = Rat(p.world(), "vte-dyna-q", rng=np.random.default_rng(0))
    hist = rat.run(["A"] * 3, epsilons=[0.1] * 3)
    ds = history_dataset(hist)
    assert ds.sizes["episode"] == 3
    np.testing.assert_array_equal(ds["steps"].values, hist.episodes["steps"])
    assert ds["steps"].attrs["long_name"] == VARIABLES["steps"].long_name
    assert ds["event_vte"].dtype == bool and ds.sizes["event"] == len(hist.events["vte"])
    assert list(ds["choice"].values) == [c or "" for c in hist.choices]
