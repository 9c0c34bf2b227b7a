"""``hcvstr export --nwb``: one NWB file per simulated subject, valid under nwbinspector.

Skipped without pynwb / nwbinspector (the optional extra ``nwb``). In-process, on a small
synthetic run of the Bett et al. spatial reversal with every trial recorded.
"""

import numpy as np
import pytest
from hcvstr.analysis.data import world_of
from hcvstr.analysis.export import (
    ExportParams,
    choice_point_passes,
    position_series,
    trial_times,
)
from hcvstr.analysis.measures import trajectory
from hcvstr.analysis.synthetic import make_dataset

from hcvstr import ConfigError
from hcvstr.cli import main

pynwb = pytest.importorskip("pynwb")
nwbinspector = pytest.importorskip("nwbinspector")

N_EPISODES = 12


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    ds = make_dataset("bett2012_spatial_reversal", n_subjects=2, seed=1,
                      record=list(range(N_EPISODES - 2)), n_episodes=N_EPISODES)
    path = tmp_path_factory.mktemp("run") / "run.nc"
    ds.to_netcdf(path, engine="netcdf4")
    return ds, path


@pytest.fixture(scope="module")
def exported(run, tmp_path_factory):
    ds, path = run
    out = tmp_path_factory.mktemp("nwb") / "nwb"
    assert main(["export", str(path), "--nwb", str(out), "--step-time", "0.25",
                 "--cell-size", "8", "--samples-per-step", "2"]) == 0
    return ds, out


def _read(path):
    io = pynwb.NWBHDF5IO(str(path), "r")
    return io, io.read()


def test_times_and_positions_by_hand():
    start, stop = trial_times(np.array([4, 0, 2]), ExportParams(step_time=0.5,
                                                                inter_trial_interval=2.0))
    assert start.tolist() == [0.0, 4.0, 6.5] and stop.tolist() == [2.0, 4.5, 7.5]
    t, xy = position_series(np.array([4.0, 4.0, 5.0]), np.array([5.0, 4.0, 4.0]), 3.0,
                            ExportParams(step_time=0.2, cell_size=10.0, samples_per_step=2))
    assert np.allclose(t, [3.0, 3.1, 3.2, 3.3, 3.4])
    # cell centres in metres, half way between cells on the odd samples
    assert np.allclose(xy, [[0.45, 0.55], [0.45, 0.50], [0.45, 0.45], [0.50, 0.45],
                            [0.55, 0.45]])
    assert choice_point_passes(np.array([1, 1, 0, 0, 1, 0, 1], bool)) == [(0, 2), (4, 5), (6, 6)]
    with pytest.raises(ConfigError, match="step_time: expected a number >0"):
        ExportParams(step_time=0)


def test_one_file_per_subject_with_trials_position_passes_and_lesion(exported):
    ds, out = exported
    files = sorted(out.glob("*.nwb"))
    assert [f.name for f in files] == sorted(
        f"bett2012_spatial_reversal_{g}-{i}.nwb" for g in ("sham", "lesion") for i in (0, 1))
    world = world_of(ds)
    for s in range(ds.sizes["subject"]):
        g, k = str(ds["group"].values[s]), int(ds["subject_in_group"].values[s])
        io, nwb = _read(out / f"bett2012_spatial_reversal_{g}-{k}.nwb")
        with io:
            trials = nwb.trials.to_dataframe()
            assert len(trials) == N_EPISODES
            assert trials["goal"].tolist() == [str(v) for v in ds["goal"].values[s]]
            assert trials["choice"].tolist() == [str(v) for v in ds["choice"].values[s]]
            assert trials["correct"].astype(bool).tolist() == ds["correct"].values[s].tolist()
            assert trials["phase"].tolist() == [str(v) for v in ds["phase"].values]
            assert set(trials["group"]) == {g}
            assert trials["recorded"].tolist() == [e < N_EPISODES - 2 for e in range(N_EPISODES)]
            dur = (trials["stop_time"] - trials["start_time"]).to_numpy()
            assert np.allclose(dur, np.maximum(ds["steps"].values[s], 1) * 0.25)
            lesion = str(ds["lesion"].values[s])
            assert f"lesion: {lesion}" in nwb.subject.description
            assert nwb.surgery == f"lesion: {lesion}" and nwb.subject.subject_id == f"{g}-{k}"
            series = nwb.processing["behavior"]["Position"]["SpatialSeries"]
            t, xy = series.timestamps[:], series.data[:]
            # the first trial's path: cell centres × 8 cm, 0.125 s a sample, from t = 0
            x, y = trajectory(ds, s, 0, world)
            n = 2 * (len(x) - 1) + 1
            assert np.allclose(t[:n], np.arange(n) * 0.125)
            assert np.allclose(xy[:n:2], np.column_stack([x + 0.5, y + 0.5]) * 0.08)
            passes = nwb.intervals["choice_point_passes"].to_dataframe()
            assert len(passes) >= N_EPISODES - 2            # every recorded path crosses C
            rows = trials.loc[passes["trial"].to_numpy()]
            assert (passes["start_time"].to_numpy() >= rows["start_time"].to_numpy()).all()
            assert (passes["stop_time"].to_numpy() <= rows["stop_time"].to_numpy()).all()


def test_nwbinspector_finds_no_error(exported):
    _, out = exported
    bad = (nwbinspector.Importance.ERROR, nwbinspector.Importance.PYNWB_VALIDATION,
           nwbinspector.Importance.CRITICAL, nwbinspector.Importance.BEST_PRACTICE_VIOLATION)
    for f in (out / "bett2012_spatial_reversal_sham-0.nwb",
              out / "bett2012_spatial_reversal_lesion-1.nwb"):
        found = [m for m in nwbinspector.inspect_nwbfile(nwbfile_path=str(f))
                 if m.importance in bad]
        assert not found, [(m.check_function_name, m.message) for m in found]


def test_existing_files_need_force_and_no_trajectories_is_refused(exported, run, tmp_path,
                                                                   capsys):
    ds, out = exported
    _, path = run
    before = {f: f.stat().st_mtime_ns for f in out.glob("*.nwb")}
    assert main(["export", str(path), "--nwb", str(out)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert {f: f.stat().st_mtime_ns for f in out.glob("*.nwb")} == before
    bare = tmp_path / "bare.nc"
    make_dataset("bett2012_spatial_reversal", n_subjects=1, seed=1, record=(),
                 n_episodes=6).to_netcdf(bare, engine="netcdf4")
    assert main(["export", str(bare), "--nwb", str(tmp_path / "n")]) == 2
    line = capsys.readouterr().err.strip()
    assert line.startswith(f"{bare}: no trajectories recorded") and "[record]" in line
    assert "\n" not in line and not (tmp_path / "n").exists()


def test_round_trip_through_the_nwb_reader(exported):
    """The export read back by the tracking importer's NWB reader: the same trials, the same path.

    Runs when ``hcvstr.analysis.tracking`` has its NWB reader; skipped before.
    """
    tracking = pytest.importorskip("hcvstr.analysis.tracking")
    read_nwb = getattr(tracking, "read_nwb", None)
    if read_nwb is None:
        pytest.skip("hcvstr.analysis.tracking has no NWB reader (read_nwb)")
    ds, out = exported
    world = world_of(ds)
    for s in range(ds.sizes["subject"]):
        g, k = str(ds["group"].values[s]), int(ds["subject_in_group"].values[s])
        got = read_nwb(out / f"bett2012_spatial_reversal_{g}-{k}.nwb")
        tr = got["trials"]
        for col, values in (("goal", ds["goal"].values[s]), ("choice", ds["choice"].values[s]),
                            ("phase", ds["phase"].values)):
            assert [str(v) for v in tr[col]] == [str(v) for v in values], col
        assert [bool(v) for v in tr["correct"]] == ds["correct"].values[s].tolist()
        assert [int(v) for v in tr["episode"]] == list(range(N_EPISODES))
        x, y = trajectory(ds, s, 0, world)
        assert np.allclose(got["x"][:2 * len(x) - 1:2], (x + 0.5) * 8.0)     # cm
        assert np.allclose(got["y"][:2 * len(y) - 1:2], (y + 0.5) * 8.0)
