"""``hcvstr compare``: the report it writes, its options, and bad input (exit 2, nothing written).

In-process (``hcvstr.cli.main``) on small synthetic datasets of the Bett et al. spatial reversal
with every trial's path recorded (analysis.synthetic).
"""

import json

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from hcvstr.analysis import compare_figures
from hcvstr.analysis.compare import compare
from hcvstr.analysis.synthetic import make_dataset
from matplotlib.figure import Figure

from hcvstr.cli import main

FIGURES = ("zidphi_by_source", "vte_since_switch", "paired_discovery", "forest", "choice_paths")


def _write(path, protocol="bett2012_spatial_reversal", seed=1, n=4, episodes=60, record=None):
    rec = list(range(episodes)) if record is None else record
    make_dataset(protocol, n_subjects=n, seed=seed, record=rec, n_episodes=episodes).to_netcdf(
        path, engine="netcdf4")
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("compare")
    return {"rats": _write(d / "rats.nc", seed=2), "model": _write(d / "model.nc", seed=1),
            "norec": _write(d / "norec.nc", record=[], episodes=30),
            "tmaze": _write(d / "tmaze.nc", "tmaze_reversal", n=2, episodes=20),
            "single": _write(d / "single.nc", "tmaze_sweep_vs_nosweep", n=2, episodes=20),
            "single2": _write(d / "single2.nc", "tmaze_sweep_vs_nosweep", seed=2, n=2,
                              episodes=20),
            "text": d / "notes.txt"}


@pytest.fixture(scope="module")
def report(files, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "r"
    status = main(["compare", str(files["rats"]), str(files["model"]), "-o", str(out),
                   "--quiet", "--margin", "0.4", "--z-within", "session", "--vte-threshold",
                   "0.5", "--cohorts", "200", "--seed", "4"])
    return status, out


@pytest.mark.slow
def test_the_report_has_every_part(report, capsys):
    status, out = report
    assert status == 0
    for name in ("report.md", "comparison.json", "tables/contrasts.csv", "tables/per_subject.csv",
                 "tables/models.csv", "tables/scorecards.csv", "tables/parameters.csv",
                 "tables/simulation.csv"):
        assert (out / name).is_file(), name
    for name in FIGURES:
        assert (out / "figures" / f"{name}.png").is_file() and (out / "figures" /
                                                                f"{name}.pdf").is_file()
    text = (out / "report.md").read_text()
    assert "## Does the model match the rats?" in text and "## Published findings" in text
    assert "bett2012-sr-sham-vte-pre-gt-post" in text
    assert "zIdPhi z-scored within session, VTE trial when zIdPhi > 0.5" in text


@pytest.mark.slow
def test_the_same_definitions_are_recorded(report):
    _, out = report
    meta = json.loads((out / "comparison.json").read_text())
    p = meta["parameters"]
    assert (p["z_within"], p["vte_threshold"], p["margin"], p["n_cohorts"], p["seed"]) == (
        "session", 0.5, 0.4, 200, 4)
    assert meta["sources"] == {"rats": "simulated", "model": "simulated"}
    assert {(v["contrast"], v["group"]) for v in meta["verdicts"]} == {
        ("discovery", "sham"), ("discovery", "lesion"), ("switch", "sham"), ("switch", "lesion")}
    assert all(v["verdict"] in ("matches", "differs", "inconclusive", "not estimable")
               for v in meta["verdicts"])
    sim = (out / "tables" / "simulation.csv").read_text().splitlines()
    simulated = [v for v in meta["verdicts"] if v["sim_percentile"] is not None]
    assert simulated and len(sim) == 1 + 200 * len(simulated)


@pytest.mark.slow
def test_an_existing_report_needs_force(report, files, capsys):
    _, out = report
    before = (out / "report.md").stat().st_mtime_ns
    assert main(["compare", str(files["rats"]), str(files["model"]), "-o", str(out)]) == 2
    assert capsys.readouterr().err.strip() == (f"{out}: exists; pass --force to write the "
                                               "report into it")
    assert (out / "report.md").stat().st_mtime_ns == before


@pytest.mark.parametrize("rats,model,extra,expected", [
    ("missing", "model", [], "no such dataset"),
    ("text", "model", [], "cannot be read as netCDF"),
    ("tmaze", "model", [], "expected datasets of one protocol"),
    ("single", "single2", ["--contrasts", "switch"], "no trial types for the contrast"),
    ("rats", "model", ["--contrasts", "lap"], "contrasts: expected a non-empty list"),
], ids=["missing", "not-netcdf", "other-protocol", "no-switch", "unknown-contrast"])
def test_bad_input_is_one_line_exit_2_nothing_written(files, tmp_path, capsys, rats, model,
                                                      extra, expected):
    files["text"].write_text("not a dataset\n")
    paths = {k: str(v) for k, v in files.items()}
    paths["missing"] = str(tmp_path / "missing.nc")
    out = tmp_path / "report"
    assert main(["compare", paths[rats], paths[model], "-o", str(out), *extra]) == 2
    err = capsys.readouterr()
    assert err.out == "" and "Traceback" not in err.err
    lines = err.err.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], lines
    assert not out.exists()


def test_no_vte_names_the_file_and_how_to_record_every_trial(files, tmp_path, capsys):
    assert main(["compare", str(files["rats"]), str(files["norec"]), "-o",
                 str(tmp_path / "r")]) == 2
    line = capsys.readouterr().err.strip()
    assert line.startswith(f"{files['norec']}: no behavioural VTE")
    assert "[record]" in line and "`episodes = [0, 1, 2, …, 29]`" in line


def test_figures_draw_on_axes_given_and_return_them(files):
    c = compare(files["rats"], files["model"], findings=())
    both = pd.concat([c.trials["rats"], c.trials["model"]], ignore_index=True)
    fig = Figure()
    axes = list(fig.subplots(1, 2))
    out_fig, out_axes = compare_figures.zidphi_histograms(both, threshold=0.25, ax=axes,
                                                          fig=fig)
    assert out_fig is fig and out_axes == axes
    f2, a2 = compare_figures.forest(c.contrasts, margin=0.3)
    assert len(a2) == 2 and isinstance(f2, Figure)
    f3, a3 = compare_figures.paired_contrast(c.per_subject)
    assert [a.get_title() for a in a3] == ["sham", "lesion"]
    # the model band of the VTE-since-switch figure is seeded: the same generator, one band
    f4, _ = compare_figures.vte_since_switch(both, rng=np.random.default_rng(1), n_cohorts=50)
    f5, _ = compare_figures.vte_since_switch(both, rng=np.random.default_rng(1), n_cohorts=50)
    band = [np.asarray(f.axes[0].collections[0].get_paths()[0].vertices) for f in (f4, f5)]
    assert np.array_equal(*band)


def test_a_tracked_rat_is_drawn_in_cm_beside_the_model(files, tmp_path):
    """A real import (a small synthetic lab): the drawn pass is that trial's samples in cm."""
    from hcvstr.analysis.synthetic_lab import make_lab_sessions
    from hcvstr.analysis.tracking import import_sessions

    session, _ = make_lab_sessions(tmp_path / "lab", n_per_group=2, n_trials=30, seed=3)
    rats = import_sessions(session)
    c = compare(rats, files["model"], findings=())
    fig, axes = compare_figures.choice_paths(c.datasets, c.trials)
    assert axes[0].get_xlabel() == "x (cm)" and axes[0].get_title().startswith("rats: ")
    line = axes[0].lines[0]
    subj, episode, _ = compare_figures._path_pick(rats, c.trials["rats"])
    t = rats["track_t"].values
    mine = ((rats["track_subject"].values == subj)
            & (rats["track_session"].values == int(rats["session"].values[subj, episode]))
            & (t >= float(rats["trial_start"].values[subj, episode]))
            & (t <= float(rats["trial_stop"].values[subj, episode])))
    assert 0 < len(line.get_xdata()) <= mine.sum()
    assert set(np.round(line.get_ydata(), 9)) <= set(np.round(rats["track_y"].values[mine], 9))
    assert axes[1].get_title().startswith("model: ")


def test_a_tracked_dataset_without_zidphi_points_at_the_zone(files, tmp_path):
    """Tracked rats that never entered the choice-point polygon: no zIdPhi, and the refusal
    says where the zone is defined."""
    from hcvstr.analysis.synthetic_lab import make_lab_sessions
    from hcvstr.analysis.tracking import import_sessions

    from hcvstr import ConfigError

    session, _ = make_lab_sessions(tmp_path / "lab", n_per_group=2, n_trials=20, seed=3)
    rats = import_sessions(session)
    rats["track_in_zone"] = xr.zeros_like(rats["track_in_zone"])
    with pytest.raises(ConfigError, match="no behavioural VTE .*zones.choice_point polygon"):
        compare(rats, files["model"], names={"rats": "rats.nc"}, findings=())
