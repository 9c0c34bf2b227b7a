"""Importing tracked rats: the session file, the readers, the dataset, and bad input."""

import re
from pathlib import Path

import numpy as np
import pytest
from hcvstr.analysis.data import check_dataset
from hcvstr.analysis.measures import trial_table
from hcvstr.analysis.synthetic_lab import make_lab_sessions
from hcvstr.analysis.tracking import import_sessions, read_sleap

from hcvstr.cli import main


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """Two rats a group, 24 trials each, as plain CSV."""
    out = tmp_path_factory.mktemp("lab")
    path, truth = make_lab_sessions(out, n_per_group=2, n_trials=24, seed=3)
    return path, truth


def _truth_by_trial(truth, ds):
    ids = list(ds["subject_id"].values)
    return truth.assign(subject=[ids.index(s) for s in truth["subject"]],
                        episode=truth["trial"]).set_index(["subject", "episode"])


def test_import_follows_the_contract_and_finds_the_planted_scans(lab):
    path, truth = lab
    ds = import_sessions(path)
    check_dataset(ds)                                  # the analysis layer's contract
    assert ds.attrs["source"] == "tracking"
    assert ds.attrs["protocol_name"] == "bett2012-spatial-reversal"
    assert ds["group"].values.tolist() == ["sham"] * 2 + ["lesion"] * 2
    assert np.isnan(ds["vte_count"].values).all() and "model only" in ds["vte_count"].comment
    assert ds["track_x"].units == "cm" and ds.sizes["event"] == 0
    files = __import__("json").loads(ds.attrs["source_files"])
    assert len(files) == 8 and all(re.fullmatch(r"[0-9a-f]{64}", f["sha256"]) for f in files)
    assert ds.attrs["idphi_window_s"] == 0.5 and ds.attrs["idphi_min_speed"] == 5.0
    t = trial_table(ds).set_index(["subject", "episode"])
    want = _truth_by_trial(truth, ds)
    assert (t["goal"] == want["goal"]).all() and (t["choice"] == want["choice"]).all()
    assert (t["trial_type"] == want["trial_type"]).all()
    assert (t["vte_behav"] == want["scan"]).all()     # every planted scan, nothing else
    assert (t["vte"] == want["scan"].astype(float)).all()
    assert np.allclose(t["idphi"], ds["idphi_tracked"].values.reshape(-1)[
        np.flatnonzero(ds["trial_present"].values.reshape(-1))])


def test_dlc_import_in_pixels_gives_the_same_trials(tmp_path):
    csv_path, truth = make_lab_sessions(tmp_path / "csv", n_per_group=1, n_trials=12, seed=5)
    dlc_path, _ = make_lab_sessions(tmp_path / "dlc", n_per_group=1, n_trials=12, seed=5,
                                    fmt="dlc")
    a, b = trial_table(import_sessions(csv_path)), trial_table(import_sessions(dlc_path))
    for col in ("goal", "choice", "correct", "trial_type", "vte_behav"):
        assert a[col].tolist() == b[col].tolist(), col
    # the outliers below the likelihood cut are interpolated over: IdPhi stays close
    assert np.allclose(a["idphi"], b["idphi"], rtol=0.1, atol=0.2)
    ds = import_sessions(dlc_path)
    assert ds["track_interpolated"].mean() == pytest.approx(0.02, abs=0.01)


def test_sleap_analysis_file_is_read_without_pickle(tmp_path):
    h5py = pytest.importorskip("h5py")
    f = tmp_path / "rat.analysis.h5"
    tracks = np.zeros((1, 2, 2, 5))
    tracks[0, 0, 1] = np.arange(5.0)                   # node "head": x = 0 … 4
    tracks[0, 1, 1] = 10.0
    with h5py.File(f, "w") as h:
        h["tracks"] = tracks
        h["node_names"] = np.array([b"tail", b"head"])
        h["point_scores"] = np.full((1, 2, 5), 0.9)
    t, x, y, score = read_sleap(f, keypoint="head", frame_rate=10.0)
    assert t.tolist() == [0, 0.1, 0.2, 0.3, 0.4] and x.tolist() == [0, 1, 2, 3, 4]
    assert (y == 10).all() and (score == 0.9).all()


def test_import_command_writes_a_dataset(lab, tmp_path, capsys):
    out = tmp_path / "rats.nc"
    assert main(["import", str(lab[0]), "-o", str(out)]) == 0
    assert out.is_file() and "4 subjects, 96 trials" in capsys.readouterr().out
    assert main(["info", str(out)]) == 0
    assert "sham" in capsys.readouterr().out
    assert main(["import", str(lab[0]), "-o", str(out)]) == 2      # exists, no --force


# ---- bad input: one line, exit 2, nothing written -----------------------------------------------

def _edit(lab, tmp_path, *, session=None, files=None):
    """A copy of the lab's files with edits: ``session`` (old, new) on sessions.toml, ``files``
    {name: (old, new)} on data files."""
    src = Path(lab[0]).parent
    dst = tmp_path / "edited"
    dst.mkdir()
    for f in src.iterdir():
        text = f.read_text(encoding="utf-8")
        if f.name == "sessions.toml" and session:
            assert session[0] in text
            text = text.replace(session[0], session[1], 1)
        if files and f.name in files:
            old, new = files[f.name]
            assert old in text
            text = text.replace(old, new, 1)
        (dst / f.name).write_text(text, encoding="utf-8")
    return dst / "sessions.toml"


BAD = {
    "missing column": dict(files={"s01_trials.csv": ("start,stop,goal", "begin,stop,goal")},
                           match=r"s01_trials\.csv: missing column 'start'"),
    "trial outside tracked time": dict(
        files={"s01_trials.csv": ("\n0.5,", "\n99999.0,")},
        match=r"s01_trials\.csv: row 2: trial .* outside the tracked time"),
    "pixels without scale": dict(session=('units = "cm"', 'units = "px"'),
                                 match=r"tracking\.units: positions in pixels need a scale"),
    "zone outside arena": dict(session=("choice_point = [[50, 50]", "choice_point = [[500, 50]"),
                               match=r"zones\.choice_point: point \[500\.0, 50\.0\] lies outside"),
    "arm mapped to no place": dict(session=('north = "N"', 'north = "X"'),
                                   match=r"arms\.north: arm 'north' is mapped to 'X', no named "
                                         r"place"),
    "unknown key": dict(session=('units = "cm"', 'unit = "cm"'),
                        match=r"tracking\.unit: unknown key \(did you mean 'units'\?\)"),
    "file of the wrong kind": dict(session=('tracking = "s01.csv"', 'tracking = "s01.nc"'),
                                   match=r"sessions\[0\]\.format: expected one of csv"),
    "DeepLabCut file named as plain CSV": dict(
        session=('units = "cm"', 'units = "cm"\nformat = "csv"'),
        files={"s01.csv": ("t,x,y", "scorer,a,b")},
        match=r"s01\.csv: a DeepLabCut CSV, not a plain position CSV"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_one_line_and_exit_2_and_nothing_written(case, lab, tmp_path, capsys):
    spec = BAD[case]
    session = _edit(lab, tmp_path, session=spec.get("session"), files=spec.get("files"))
    if case == "file of the wrong kind":              # a netCDF file named as the tracking
        (session.parent / "s01.nc").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 64)
    out = tmp_path / "rats.nc"
    capsys.readouterr()
    assert main(["import", str(session), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert re.search(spec["match"], err), err
    assert not out.exists() and not list(tmp_path.glob("*.nc*"))


def test_a_binary_file_given_as_csv_is_refused(lab, tmp_path, capsys):
    session = _edit(lab, tmp_path, session=('tracking = "s01.csv"', 'tracking = "s01.bin"\n'
                                                                    'format = "csv"'))
    (session.parent / "s01.bin").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 64)
    assert main(["import", str(session), "-o", str(tmp_path / "r.nc")]) == 2
    assert re.search(r"s01\.bin: a binary file, not a position CSV", capsys.readouterr().err)


def test_a_mapping_with_two_sessions_of_one_rat(lab):
    from hcvstr.analysis.data import tomllib

    path = Path(lab[0])
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    first = raw["sessions"][0]
    raw["sessions"] = [dict(first, name="day1"), dict(first, name="day2")]
    ds = import_sessions(raw, base=path.parent)
    n = len(lab[1][lab[1]["subject"] == first["subject"]])
    assert ds.sizes["subject"] == 1 and ds.sizes["episode"] == 2 * n
    assert ds["session"].values[0].tolist() == [0] * n + [1] * n
    t = trial_table(ds, z_within="session")
    assert np.allclose(t.groupby(ds["session"].values[0])["zidphi"].mean(), 0, atol=1e-12)
    assert (t["vte_behav"].to_numpy()[:n] == t["vte_behav"].to_numpy()[n:]).all()


def test_deeplabcut_without_a_frame_rate_is_refused(tmp_path, capsys):
    path, _ = make_lab_sessions(tmp_path, n_per_group=1, n_trials=3, seed=1, fmt="dlc")
    text = path.read_text(encoding="utf-8")
    path.write_text(text.replace("frame_rate = 30\n", ""), encoding="utf-8")
    assert main(["import", str(path), "-o", str(tmp_path / "r.nc")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "tracking.frame_rate" in err and "has no times" in err
    assert not (tmp_path / "r.nc").exists()


def test_trials_of_one_index_must_share_a_phase(lab, tmp_path, capsys):
    session = _edit(lab, tmp_path, files={"l01_trials.csv": (",serial-reversal\n",
                                                              ",acquisition\n")})
    assert main(["import", str(session), "-o", str(tmp_path / "r.nc")]) == 2
    assert "trial 0 is phase 'serial-reversal' for one subject and 'acquisition'" in \
        capsys.readouterr().err
