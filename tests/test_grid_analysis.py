"""The analysis of a grid: a covariate finding's slope, dose-response tables and figures, the
report's grid steps."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from _shared import MINI
from hcvstr.analysis import grids
from hcvstr.analysis.findings import Finding, _check_design, evaluate, load_findings, with_axes

from hcvstr import ConfigError

DOSES = (0.0, 0.25, 0.5, 0.75, 1.0)


def planted(seed: int, *, slope: float, shrink: float, n_rats: int = 6,
            n_trials: int = 40) -> pd.DataFrame:
    """Rats at five lesion fractions x: ``correct`` Bernoulli with logit 1 + slope·x; ``vte``
    Gaussian, 1.0·(1 − shrink·x) higher on the first half (pre) than on the second (post)."""
    rng = np.random.default_rng(seed)
    rows, s = [], 0
    for x in DOSES:
        for _ in range(n_rats):
            u = rng.normal(0, 0.3)
            for k in range(n_trials):
                pre = k < n_trials // 2
                p = 1 / (1 + np.exp(-(1 + slope * x + u)))
                vte = u + pre * (1.0 - shrink * x) + rng.normal(0, 0.5)
                rows.append((s, k, x, bool(rng.random() < p), vte, "pre" if pre else "post"))
            s += 1
    return pd.DataFrame(rows, columns=["subject", "episode", "hippocampus", "correct", "vte",
                                       "trial_type"]).assign(group="dose")


def _shipped(fid: str) -> Finding:
    return next(f for f in load_findings() if f.id == fid)


@pytest.mark.parametrize("slope, shrink, verdict", [(-3.0, 1.0, "yes"), (0.0, 0.0, "no")])
def test_the_dose_response_findings_read_the_slope(slope, shrink, verdict):
    """Planted slopes of −3 (log odds per unit) and a pre − post VTE difference of 1 − x are
    found (p < 0.05 with 30 rats); flat data are not (seeded: the planted-null rows give p > 0.05
    at this seed, as a fixed rule would)."""
    t = planted(1, slope=slope, shrink=shrink)
    acc = evaluate(_shipped("hippocampal-dose-accuracy-falls"), t)
    vte = evaluate(_shipped("hippocampal-dose-vte-difference-shrinks"), t)
    assert acc["formula"] == "logit P(correct = 1) = x; clusters = subject"
    assert vte["formula"] == "vte ~ x * c + (1 | subject)"
    assert acc["n_subjects"] == vte["n_subjects"] == 30
    if verdict == "yes":
        assert acc["estimate"] == pytest.approx(-3.0, abs=0.8) and acc["p"] < 0.001
        assert vte["estimate"] == pytest.approx(-1.0, abs=0.3) and vte["p"] < 0.001
    else:
        assert acc["p"] > 0.05 and vte["p"] > 0.05


def test_a_covariate_finding_without_the_axis_is_not_tested():
    t = planted(1, slope=0.0, shrink=0.0).drop(columns="hippocampus")
    row = evaluate(_shipped("hippocampal-dose-accuracy-falls"), t)
    assert row["reproduced"] == "not tested" and "no grid axis 'hippocampus'" in row["note"]


@pytest.mark.parametrize("change, message", [
    ({"test": "welch"}, "test: expected mixedlm or gee_logit, no groups and a direction"),
    ({"groups": ("sham",)}, "test: expected mixedlm or gee_logit, no groups and a direction"),
    ({"test": "gee_logit", "levels": (("pre", {"trial_type": "pre"}),
                                      ("post", {"trial_type": "post"}))},
     "test: expected mixedlm for a covariate × level interaction"),
])
def test_a_covariate_finding_checks_its_design(change, message):
    import dataclasses

    f = dataclasses.replace(_shipped("hippocampal-dose-accuracy-falls"), **change)
    with pytest.raises(ConfigError, match=message):
        _check_design(f, "findings.toml")


def test_dose_response_means_per_rat_then_over_rats_with_a_seeded_band():
    t = pd.DataFrame({"subject": [0, 0, 1, 1, 2, 2, 3], "episode": [0, 1, 0, 1, 0, 1, 0],
                      "hippocampus": [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0 + 0 * 3],
                      "steps": [2, 4, 6, 6, 10, 20, 1]})
    t.loc[6, "subject"] = 3
    table = grids.dose_response(t, "steps", "hippocampus")
    # rats 0 and 1: means 3 and 6 → 4.5; rats 2 and 3: 15 and 1 → 8
    assert table["mean"].tolist() == [4.5, 8.0] and table["n_rats"].tolist() == [2, 2]
    assert (table["ci_low"] >= [3, 1]).all() and (table["ci_high"] <= [6, 15]).all()
    again = grids.dose_response(t, "steps", "hippocampus")
    assert table.equals(again)
    other = grids.dose_response(t, "steps", "hippocampus", seed=1)
    assert other["mean"].equals(table["mean"])


def test_the_pre_post_difference_is_per_rat():
    t = planted(2, slope=0.0, shrink=1.0, n_rats=2, n_trials=4)
    rats = grids.per_rat_values(t, grids.PRE_POST, "hippocampus")
    r0 = t[t["subject"] == 0]
    expected = (r0.loc[r0["trial_type"] == "pre", "vte"].mean()
                - r0.loc[r0["trial_type"] == "post", "vte"].mean())
    assert rats.loc[rats["subject"] == 0, grids.PRE_POST].item() == pytest.approx(expected)
    assert grids.grid_measures(t) == ["correct", "vte", grids.PRE_POST]


def test_the_plots_take_and_return_fig_and_ax():
    from matplotlib.figure import Figure

    t = planted(3, slope=-2.0, shrink=1.0, n_rats=2, n_trials=6)
    table = grids.dose_response(t, "correct", "hippocampus", n_boot=50)
    fig, ax = grids.plot_dose_response(table, "correct", "hippocampus")
    assert isinstance(fig, Figure) and ax.get_xlabel() == "hippocampus"
    given = Figure()
    axes = given.subplots(1, 2)
    assert grids.plot_dose_response(table, "correct", "hippocampus", ax=axes[0],
                                    fig=given) == (given, axes[0])
    t["beta"] = np.where(t["subject"] % 2 == 0, 0.5, 1.0)
    fig2, ax2 = grids.plot_heatmap(t, "correct", ("hippocampus", "beta"), ax=axes[1], fig=given)
    assert (fig2, ax2) == (given, axes[1]) and ax2.get_ylabel() == "hippocampus"


GRID = MINI + '''
[[grids]]
name = "dose"
axes.lesion.hippocampus = [0.0, 0.5, 1.0]
axes.r_goal = [1.0, 2.0]
'''


@pytest.mark.slow
def test_the_report_draws_and_fits_a_grid(tmp_path):
    from hcvstr.analysis.measures import trial_table
    from hcvstr.analysis.report import _Report, _step_grid_figures, _step_grid_fits

    from hcvstr.cohort import run_protocol
    from hcvstr.protocol import parse_protocol

    ds = run_protocol(parse_protocol(GRID, source="g.toml"))
    t = trial_table(ds)
    # r_goal is a trial-table column too (the trial's reward): the axis is grid.r_goal
    assert "grid.r_goal" in with_axes(t, ds) and "hippocampus" in with_axes(t, ds)
    r = _Report(tmp_path)
    made = _step_grid_figures(ds, t, r)
    assert made == ("figures/grid_hippocampus.png, figures/grid_r_goal.png, "
                    "figures/grid_dose_hippocampus_r_goal.png")
    assert all((tmp_path / p).is_file() for p in made.split(", "))
    _step_grid_fits(ds, t, r)
    fits = pd.read_csv(tmp_path / "tables" / "grid_axis_fits.csv")
    assert fits[["axis", "measure"]].values.tolist() == [
        [a, m] for a in ("hippocampus", "r_goal")
        for m in ("correct", "vte", "steps", "path_length", grids.PRE_POST)]
    assert fits["term"].tolist() == ["x", "x", "x", "x", "x:c"] * 2 and "p_holm" in fits
    plain = run_protocol(parse_protocol(MINI, source="m.toml"))
    assert _step_grid_figures(plain, trial_table(plain), _Report(tmp_path / "p")).startswith(
        "no numeric grid axis")
