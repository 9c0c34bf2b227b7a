"""report.md shows each statistic's caveat next to its number, never "nan" or a degenerate CI."""

import re
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from _analysis_data import make_dataset
from hcvstr.analysis import open_result, report, stats
from hcvstr.analysis.report import write_report
from test_stats_degenerate import F_MIXED, zero_variance_trials

from hcvstr.studies import reproduction_tables


def test_a_refitted_mixed_model_says_so_in_its_summary_and_title():
    table = stats.mixed_model(zero_variance_trials(n_rats=6, n_trials=60), F_MIXED)
    row = table.iloc[-1]
    text = report._model_summary(row)
    assert "refitted as OLS" in text and "nan" not in text.lower()
    assert "cluster-robust OLS" in report._refit_title(table)


def test_an_unestimable_row_reads_not_estimable_not_nan():
    row = SimpleNamespace(estimate=np.nan, ci_low=np.nan, ci_high=np.nan,
                          note="not estimable: quasi-complete separation (sham: every trial 1)")
    text, why = report._observed(row)
    assert text == "not estimable" and why.startswith("not estimable: quasi-complete separation")
    ok = SimpleNamespace(estimate=1.5, ci_low=1.0, ci_high=2.0,
                         note="GEE; no variance: every rat the same")
    assert report._observed(ok) == ("1.5 [1, 2], no variance", "no variance: every rat the same")
    refit = SimpleNamespace(estimate=0.48, ci_low=0.287, ci_high=0.673,
                            note="REML; mixed model degenerate: variance at 0; refitted as OLS")
    assert report._observed(refit)[0] == "0.48 [0.287, 0.673], refit: cluster-robust OLS"
    gee = SimpleNamespace(estimate=2.39, ci_low=2.23, ci_high=2.56, note="GEE", test="gee_logit")
    assert report._observed(gee) == ("2.39 [2.23, 2.56]", "")     # its scale: the unit column
    warned = SimpleNamespace(estimate=8.34, ci_low=7.68, ci_high=9.0,
                             note="REML; optimiser warning (random-intercept variance may be at 0)")
    assert report._observed(warned) == ("8.34 [7.68, 9], optimiser warning",
                                        "optimiser warning (random-intercept variance may be at 0)")


def test_every_estimate_says_its_unit_or_scale():
    def unit(test, measure):
        return report.unit_of_estimate(SimpleNamespace(test=test, measure=measure))

    assert unit("gee_logit", "correct") == "log OR"
    assert unit("mixedlm", "vte") == unit("tost_paired", "per-rat mean of vte") == "VTE / trial"
    assert unit("welch", "per-rat sd of path_length") == "cells"
    assert unit("tost_ind", "per-rat mean of correct") == "fraction correct"
    assert unit("binomial", "per-rat first selected trial: route_after_block") == \
        "fraction of rats"
    assert unit("welch", "per-rat mean of alley_entries") == "entries / trial"
    assert unit("welch", "per-rat mean of new_column") == "new_column"   # named, never blank
    card = pd.DataFrame({"id": ["a"], "contrast": ["sham − lesion"], "expected": ["> 0"],
                         "estimate": [2.41], "ci_low": [2.14], "ci_high": [2.69],
                         "p_adjusted": [1e-6], "reproduced": ["yes"], "note": ["GEE"],
                         "test": ["gee_logit"], "measure": ["correct"]})
    lines = report._findings_md(card)
    assert any("| observed [CI] | unit |" in ln for ln in lines)
    assert "| 2.41 [2.14, 2.69] | log OR |" in "\n".join(lines)


def test_the_share_of_choices_at_the_previous_goal_is_counted_per_rat_and_block():
    # rat 0: block 0 goal A, block 1 goal B (choices A, A, B); rat 1: one block only
    t = pd.DataFrame({"subject": [0, 0, 0, 0, 0, 1, 1], "episode": [0, 1, 2, 3, 4, 0, 1],
                      "block": [0, 0, 1, 1, 1, 0, 0], "goal": ["A", "A", "B", "B", "B", "C", "C"],
                      "choice": ["A", "A", "A", "A", "B", "C", "C"]})
    assert report._share_at_previous_goal(t) == pytest.approx(2 / 3)
    assert np.isnan(report._share_at_previous_goal(t[t["subject"] == 1]))


def test_the_findings_table_keeps_each_cell_short_and_explains_each_caveat_once():
    """Cells of at most 80 characters: a caveat is a short mark and a numbered note under the
    table, one note per distinct explanation (two rows with the same one share it)."""
    why = "not estimable: quasi-complete separation (every trial correct); " + "x" * 120
    card = pd.DataFrame({
        "id": ["a", "b", "c"], "contrast": ["sham − lesion"] * 3, "expected": ["< 0"] * 3,
        "estimate": [np.nan, np.nan, 0.5], "ci_low": [np.nan, np.nan, 0.1],
        "ci_high": [np.nan, np.nan, 0.9], "p_adjusted": [np.nan, np.nan, 0.01],
        "reproduced": ["not tested", "not tested", "yes"], "note": [why, why, "REML"]})
    lines = report._findings_md(card)
    rows = [ln for ln in lines if ln.startswith("| ") and not ln.startswith("| finding")]
    cells = [c.strip() for ln in rows for c in ln.strip("|").split("|")]
    assert max(len(c) for c in cells) <= 80
    assert sum("(note 1)" in ln for ln in rows) == 2 and "(note 2)" not in "".join(lines)
    assert lines.count(f"1. {why}") == 1
    # a control's long reading and a long trial selection go to notes too
    reading = "carried by the ventral-striatal gate, not the forward sweep: " + "y" * 60
    selection = "trials phase = block-A, first = 1, and a selection longer than a cell"
    card = pd.DataFrame({
        "id": ["claim", "ctl"], "contrast": [f"share of rats with Y − chance 0.333; {selection}",
                                             "vte-dyna-q − gated-no-sweep"],
        "expected": ["> 0"] * 2, "estimate": [0.5, 0.2], "ci_low": [0.1, -0.1],
        "ci_high": [0.9, 0.5], "p_adjusted": [0.01, 0.3], "reproduced": ["yes", "no"],
        "note": ["", ""], "role": ["claim", "ablation"], "of": ["", "claim"],
        "reading": ["", reading]})
    lines = report._findings_md(card)
    rows = [ln for ln in lines if ln.startswith("| ") and not ln.startswith("| finding")]
    assert max(len(c.strip()) for ln in rows for c in ln.strip("|").split("|")) <= 80
    assert "| no (note 2) |" in "\n".join(rows)
    assert f"1. claim selects {selection}." in lines and f"2. *{reading}*" in lines


def test_the_doc_tables_name_the_refit():
    row = {"test": "mixedlm", "reproduced": "yes", "statistic": 2.0, "df": 8, "p": 0.01,
           "note": "mixed model degenerate (x); refitted as OLS, bias-reduced cluster-robust SE"}
    assert reproduction_tables._test(row).startswith("cluster-robust OLS")
    row["note"] = "REML"
    assert reproduction_tables._test(row).startswith("mixed model")


@pytest.mark.slow
def test_report_md_has_no_nan_and_the_criterion_table_keeps_the_statistics_note(tmp_path):
    path = tmp_path / "sr.nc"
    make_dataset("bett2012_spatial_reversal", n_subjects=3, seed=4).to_netcdf(path)
    md = write_report(path, tmp_path / "r", progress=lambda *_: None).path.read_text()
    assert not re.search(r"\bnan\b", md, flags=re.IGNORECASE)
    assert "bootstrap CI band" in md
    rows = [ln for ln in md.splitlines() if ln.startswith("| ") and "| finding |" not in ln]
    assert rows and max(len(c.strip()) for ln in rows for c in ln.strip("|").split(" | ")) <= 80
    # the captions say what is drawn: a serial reversal's rug, no dashed switch lines
    assert "ticks under the plot" in md and "dashed lines: goal switches" not in md
    # the reading notes: the one df rule, the criterion as counted (its run included), and a
    # group flagged as never learning that met the criterion in its first block explained
    reading = md[md.index("## Reading this report"):md.index("## Figures")]
    assert "between–within rule" in reading and "up to and including" in reading
    assert "within-rat term: df from trials" in md     # beside each such t in the statistics
    found = [report.Anomaly("never_learned", "lesion", "", "lesion never learned")]
    ds = open_result(path)
    from hcvstr.analysis.measures import trial_table
    t = trial_table(ds)
    text = "\n".join(report._contradictions(ds, t, report._criterion_of(ds, t), found))
    crit = stats.episodes_to_criterion(t, measure="correct", window=5)
    mean = crit[(crit["block"] == 0) & (crit["group"] == "lesion")]["episodes_to_criterion"]
    assert f"after {mean.mean():.1f} trials" in text and "first block only" in text
    crit = pd.read_csv(tmp_path / "r" / "tables" / "episodes_to_criterion_tests.csv")
    welch = crit[crit["analysis"] != "describe"]
    assert welch["note"].str.contains("censored").all()
