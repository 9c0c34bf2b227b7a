"""The model as a lab's rats, end to end: ``hcvstr export --nwb`` → session file → ``hcvstr import``
→ ``compare`` against a model run of another seed.

A model run of the shipped Bett et al. spatial reversal (10 sham + 10 lesioned rats, 300
trials, only its ``[record]`` changed: every trial's path) is exported as NWB at 30 Hz (0.2 s a
step, 10 cm cells, 6 samples a step), described by a session file whose zones are in the
export's coordinates (metres: the choice-point polygon is the model's choice-point zone, the
choice cell and its neighbours, and each arm zone the named place's cell, both from the
protocol's layout and the export's cell size) and imported by the command line. Then:

(a) the import's trial table is the run's (choice, goal, correct, phase, group and the
    pre/post-discovery labels), and its zIdPhi follows the model's (the exported path at 30 Hz
    and 50 cm/s against the model side's 0.25 s a step: correlation > 0.99; measured 0.9993,
    median |difference| 0.006);
(b) beside a run of another seed every contrast "matches" (TOST, margin 0.3; measured model −
    rats [90 % CI]: discovery, sham 0.028 [−0.060, 0.115], lesion −0.093 [−0.267, 0.081];
    switch, sham −0.009 [−0.048, 0.030], lesion −0.010 [−0.124, 0.104]). Model against model
    without the import gives the same to < 0.01 (discovery, sham 0.034). With 150 trials a rat
    the lesioned rats' discovery contrast is inconclusive (90 % CI [−0.27, 0.32], just beyond
    the margin): 300 trials are what give this check its power;
(c) with the effect reversed it "differs": in each sham rat every pre-discovery trial exchanges
    its tracked time window (the path its IdPhi is computed on) with a post-discovery trial
    drawn at random (a seeded Generator), the trial labels kept — the rats now deliberate after
    discovery, not before: measured rats −0.51 against the model's 1.01, model − rats 1.52
    [90 % CI 1.43, 1.61], "differs"; the lesioned rats, untouched, still match.

39 s of CPU once the model is compiled (38 s wall at load 1, 67 s at load 3): the two runs, the
export, the import, and two comparisons of about 6 s each.
"""

import dataclasses

import numpy as np
import pytest
import xarray as xr

pytest.importorskip("pynwb")

from hcvstr.analysis.compare import CompareParams, compare  # noqa: E402
from hcvstr.analysis.data import world_of  # noqa: E402
from hcvstr.analysis.measures import choice_zone, trial_table  # noqa: E402

from hcvstr.cli import main  # noqa: E402
from hcvstr.cohort import run_protocol  # noqa: E402
from hcvstr.protocol import load_protocol  # noqa: E402

pytestmark = pytest.mark.slow

SUBJECTS, N_TRIALS = 10, 300      # the shipped cohort and length: power for every contrast
STEP_S, CELL_CM, SAMPLES = 0.2, 10.0, 6
PARAMS = CompareParams(seed=3)


def _run(seed):
    p = load_protocol("bett2012_spatial_reversal").shortened(subjects=SUBJECTS, seed=seed)
    assert sum(ph.episodes for ph in p.phases) == N_TRIALS
    return run_protocol(dataclasses.replace(p, record=tuple(range(N_TRIALS))))


def _box(c0, c1, r0, r1, cell_m):
    """The cells' square in metres (corners), as a TOML array."""
    pts = [(c0, r0), (c1 + 1, r0), (c1 + 1, r1 + 1), (c0, r1 + 1)]
    return "[" + ", ".join(f"[{c * cell_m:g}, {r * cell_m:g}]" for c, r in pts) + "]"


def session_file(ds, nwb_dir_name):
    """The session file of an export: zones in metres from the layout and the cell size."""
    world = world_of(ds)
    cell_m = CELL_CM / 100.0
    rows, cols = np.nonzero(choice_zone(world, 1))   # the model's zone: C and its neighbours
    lines = ['protocol = "bett2012_spatial_reversal"', "", "[tracking]", 'format = "nwb"',
             'units = "m"                # the zones below, like the NWB positions', "",
             "[zones]",
             "choice_point = " + _box(cols.min(), cols.max(), rows.min(), rows.max(), cell_m),
             "", "[zones.arms]             # each named place's cell"]
    lines += [f"{name} = {_box(int(cx), int(cx), int(cy), int(cy), cell_m)}"
              for name, (cx, cy) in world.layout.places.items()]
    prefix = ds.attrs["protocol_name"]
    for s in range(ds.sizes["subject"]):
        g, k = str(ds["group"].values[s]), int(ds["subject_in_group"].values[s])
        lines += ["", "[[sessions]]", f'tracking = "{nwb_dir_name}/{prefix}_{g}-{k}.nwb"']
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("model_as_rats")
    rats, other = _run(7), _run(1)
    rats.to_netcdf(folder / "rats_model.nc", engine="netcdf4")
    return folder, rats, other


@pytest.fixture(scope="module")
def imported(runs):
    folder, rats, _ = runs
    assert main(["export", str(folder / "rats_model.nc"), "--nwb", str(folder / "nwb"),
                 "--step-time", str(STEP_S), "--cell-size", str(CELL_CM),
                 "--samples-per-step", str(SAMPLES)]) == 0
    (folder / "sessions.toml").write_text(session_file(rats, "nwb"), encoding="utf-8")
    assert main(["import", str(folder / "sessions.toml"), "-o", str(folder / "rats.nc")]) == 0
    with xr.open_dataset(folder / "rats.nc", engine="netcdf4") as ds:
        return ds.load()


def _row(c, contrast, group):
    r = c.contrasts[(c.contrasts["contrast"] == contrast) & (c.contrasts["group"] == group)]
    assert len(r) == 1
    return r.iloc[0]


def _says(row):
    return (f"{row['verdict']}: model − rats {row['difference']:.3f}, 90 % CI "
            f"[{row['tost_ci_low']:.3f}, {row['tost_ci_high']:.3f}]")


def test_the_import_gives_back_the_runs_trial_table(runs, imported):
    _, rats, _ = runs
    a, b = trial_table(rats), trial_table(imported)
    assert imported.attrs["source"] == "tracking" and len(a) == len(b) == 2 * SUBJECTS * N_TRIALS
    for col in ("choice", "goal", "correct", "phase", "group", "subject_in_group",
                "trial_type"):
        assert a[col].astype(str).tolist() == b[col].astype(str).tolist(), col
    both = a["zidphi"].notna() & b["zidphi"].notna()
    assert both.mean() > 0.99                     # a pass on (almost) every trial of each
    assert np.corrcoef(a["zidphi"][both], b["zidphi"][both])[0, 1] > 0.99


def test_beside_another_seed_every_contrast_matches(runs, imported):
    _, _, other = runs
    c = compare(imported, other, params=PARAMS, findings=())
    for contrast in ("discovery", "switch"):
        for group in ("sham", "lesion"):
            row = _row(c, contrast, group)
            assert row["verdict"] == "matches", (contrast, group, _says(row))
            assert abs(row["difference"]) < 0.15, (contrast, group, _says(row))


def _swap_pre_post(ds, group="sham", seed=0):
    """Each pre-discovery trial of ``group`` takes the tracked window of a random post trial.

    The windows (``trial_start``/``trial_stop``, the pass and its stored IdPhi) are exchanged;
    goals, choices and hence the trial labels are kept, so the paths of deliberation now fall
    on the post-discovery trials.
    """
    t = trial_table(ds)
    out = ds.copy(deep=True)
    rng = np.random.default_rng(seed)
    keys = ("trial_start", "trial_stop", "cp_enter", "cp_exit", "idphi_tracked")
    arr = {k: out[k].transpose("subject", "episode").values.copy() for k in keys}
    subjects = out["subject"].values.tolist()
    for s, g in t[t["group"] == group].groupby("subject"):
        i = subjects.index(s)
        pre = g["episode"][g["trial_type"] == "pre"].to_numpy()
        post = g["episode"][g["trial_type"] == "post"].to_numpy()
        partner = rng.choice(post, size=min(len(pre), len(post)), replace=False)
        for a, b in zip(pre, partner, strict=False):
            for k in keys:
                arr[k][i, a], arr[k][i, b] = arr[k][i, b], arr[k][i, a]
    for k in keys:
        out[k] = (("subject", "episode"), arr[k])
    return out


def test_with_the_effect_reversed_the_sham_discovery_contrast_differs(runs, imported):
    _, _, other = runs
    rev = _swap_pre_post(imported)
    c = compare(rev, other, params=PARAMS, findings=())
    row = _row(c, "discovery", "sham")
    assert row["verdict"] == "differs", _says(row)
    assert row["rats_effect"] < 0 < row["model_effect"], _says(row)
    assert row["tost_ci_low"] > 0.3, _says(row)   # the whole interval beyond the margin
    assert _row(c, "discovery", "lesion")["verdict"] == "matches"      # untouched
