"""Degenerate fits say so: refitted by a method valid there, or "not estimable" with the reason.

Planted effects in data built so that the random-intercept variance is exactly zero (every rat of
a group has the same mean), a quasi-completely separated binary outcome, a design with an empty
cell, and per-rat values without variance; a normal data set gives exactly what it gave before.
"""

import math
from collections import namedtuple

import numpy as np
import pandas as pd
import pytest
import statsmodels.formula.api as smf
from _analysis_data import planted_binary, planted_trials
from hcvstr.analysis import stats
from hcvstr.analysis.data import MissingData

F_MIXED = "vte ~ C(group, Treatment('lesion')) * C(trial_type, Treatment('post'))"
T_GROUP = "C(group, Treatment('lesion'))[T.sham]"
T_PRE = "C(trial_type, Treatment('post'))[T.pre]"
T_INTER = "C(group, Treatment('lesion'))[T.sham]:C(trial_type, Treatment('post'))[T.pre]"
GROUP, PRE = 1.0, 2.0


def zero_variance_trials(n_rats: int = 10, n_trials: int = 300, pre: float = 0.6,
                         seed: int = 0) -> pd.DataFrame:
    """VTE with no rat-to-rat variance of the mean: σ²_u = 0 exactly.

    The shape of the shipped ``bett2012_spatial_reversal`` (ten rats a group, 300 trials, more
    pre- than post-discovery trials), where today's REML fit ends at σ²_u = 0 with an infinite
    likelihood and intervals of ±10⁶. Sham is ``GROUP`` above lesion after discovery and
    pre-discovery trials are ``PRE`` above post in both groups (no interaction). Rat i's own
    pre − post effect is ``PRE + s_i`` with ``s`` spread evenly around 0 within each group, its
    post mean ``-pre · s_i`` and its pre mean ``(1 − pre) · s_i`` off the group's, so every rat's
    overall mean is its group's exactly; within-rat noise is centred in each rat and trial type.
    Ordinary least squares then recovers the planted effects exactly.
    """
    rng = np.random.default_rng(seed)
    slopes = np.linspace(-0.6, 0.6, n_rats)
    n_pre = round(n_trials * pre)
    rows = []
    for g, base in (("sham", GROUP), ("lesion", 0.0)):
        for i, s in enumerate(slopes):
            subject = f"{g}{i}"
            for tt, mu, n in (("pre", base + PRE + (1 - pre) * s, n_pre),
                              ("post", base - pre * s, n_trials - n_pre)):
                e = rng.normal(0, 2.0, n)
                rows += [(subject, g, tt, mu + v) for v in e - e.mean()]
    return pd.DataFrame(rows, columns=["subject", "group", "trial_type", "vte"])


@pytest.fixture(scope="module")
def zero_fit():
    d = zero_variance_trials()
    return d, stats.mixed_model(d, F_MIXED).set_index("term")


def test_zero_random_variance_is_refitted_by_cluster_robust_ols(zero_fit):
    d, t = zero_fit
    assert (t["analysis"] == "cluster-robust OLS (mixed model degenerate)").all()
    assert t["note"].str.contains("random-intercept variance at 0").all()
    assert t["note"].str.contains("cluster-robust SE by subject").all()
    # the planted effects, exactly (OLS = the REML solution at σ²_u = 0), within 1e-9
    assert t.loc[T_GROUP, "estimate"] == pytest.approx(GROUP, abs=1e-9)
    assert t.loc[T_PRE, "estimate"] == pytest.approx(PRE, abs=1e-9)
    assert t.loc[T_INTER, "estimate"] == pytest.approx(0.0, abs=1e-9)
    assert (t["df"] == 20 - 4).all()  # n_subjects − p


def test_zero_random_variance_intervals_are_sane(zero_fit):
    d, t = zero_fit
    # every interval covers its planted value and has the width of the per-rat summary test:
    # the SE is within a factor 2 of the paired / Welch test on the rats' own means
    rats = d.groupby(["subject", "group", "trial_type"])["vte"].mean().unstack()
    diff = rats["pre"] - rats["post"]
    post = rats["post"].groupby(level="group")
    checks = {T_PRE: (PRE, stats.paired(rats["pre"], rats["post"]).iloc[0]),
              T_GROUP: (GROUP, stats.welch(post.get_group("sham"), post.get_group("lesion"))
                        .iloc[0]),
              T_INTER: (0.0, stats.welch(diff.xs("sham", level="group"),
                                         diff.xs("lesion", level="group")).iloc[0])}
    for term, (planted, summary) in checks.items():
        row = t.loc[term]
        assert row["ci_low"] < planted < row["ci_high"], term
        se = (row["ci_high"] - row["ci_low"]) / 2
        se_rats = (summary["ci_high"] - summary["ci_low"]) / 2
        assert 0.5 < se / se_rats < 2.0, term
    assert t.loc[T_GROUP, "p"] < 0.001 and t.loc[T_PRE, "p"] < 0.001
    assert t.loc[T_INTER, "p"] > 0.5


def test_the_shipped_failure_a_likelihood_at_infinity_is_caught():
    # the shape of bett2012_spatial_reversal: a broken REML solution (σ²_u = 0, likelihood +inf,
    # SEs of 10⁷) is degenerate by the design-effect bound
    class Broken:
        cov_re = np.array([[0.0]])
        scale, llf = 1.0, np.inf
        bse_fe = np.array([5e6, 8e6, 0.4, 0.6])

    x = np.column_stack([np.ones(40), np.repeat([0, 1], 20), np.tile([0, 1], 20),
                         np.repeat([0, 1], 20) * np.tile([0, 1], 20)]).astype(float)
    why = stats._mixed_degenerate(Broken(), x, np.repeat(np.arange(4), 10))
    assert "random-intercept variance at 0" in why and "likelihood not finite" in why
    assert "design-effect bound" in why
    Broken.cov_re, Broken.llf = np.array([[0.5]]), -10.0
    assert stats._mixed_degenerate(Broken(), x, np.repeat(np.arange(4), 10)).startswith(
        "an SE ")


def test_a_normal_mixed_model_is_unchanged():
    d = planted_trials(5, group=1.0, within=0.5, subject_sd=0.7)
    t = stats.mixed_model(d, F_MIXED).set_index("term")
    assert (t["analysis"] == "mixed model").all()
    assert not t["note"].str.contains("degenerate|not estimable").any()
    ref = smf.mixedlm(F_MIXED, d, groups=d["subject"]).fit(reml=True)
    for term in ref.fe_params.index:
        assert t.loc[term, "estimate"] == ref.fe_params[term]   # bit for bit
        assert t.loc[term, "ci_low"] < t.loc[term, "estimate"] < t.loc[term, "ci_high"]


def test_an_empty_cell_is_not_estimable():
    d = planted_trials(1, within=1.0)
    d = d[~((d["group"] == "lesion") & (d["trial_type"] == "pre"))]
    t = stats.mixed_model(d, F_MIXED)
    assert t["note"].str.startswith("not estimable: the design is singular").all()
    assert t[["estimate", "ci_low", "ci_high", "p"]].isna().all().all()


def separated_trials() -> pd.DataFrame:
    """Sham rats are correct on every trial; lesioned rats on about 60 %."""
    d = planted_binary(3, log_odds=0.0)
    d.loc[d["group"] == "sham", "correct"] = True
    return d


def test_separation_is_not_estimable_with_the_reason():
    t = stats.logistic_gee(separated_trials(), "correct ~ C(group, Treatment('lesion'))")
    assert t[["estimate", "ci_low", "ci_high", "statistic", "p", "effect_size"]].isna().all().all()
    note = t["note"].iloc[0]
    assert note.startswith("not estimable: quasi-complete separation")
    assert "all 320 trials correct = 1 where group = sham" in note
    assert (t["analysis"] == "logistic GEE").all() and (t["n_obs"] == 640).all()


def test_separation_of_a_within_contrast_is_found_too():
    d = planted_binary(4, log_odds=0.5)
    d["phase"] = np.tile(["early", "late"], len(d) // 2)
    d.loc[d["phase"] == "late", "correct"] = False
    t = stats.logistic_gee(d, "correct ~ C(phase, Treatment('early')) + C(group)")
    assert t["note"].str.contains("quasi-complete separation").all()
    assert t["p"].isna().all()


def test_a_normal_logistic_gee_is_unchanged():
    t = stats.logistic_gee(planted_binary(2, log_odds=1.0),
                           "correct ~ C(group, Treatment('lesion'))")
    assert t["note"].eq("GEE, exchangeable, bias-reduced sandwich SE").all()
    assert np.isfinite(t[["estimate", "ci_low", "ci_high", "p"]].to_numpy()).all()


def test_per_rat_tests_without_variance_give_no_interval():
    w = stats.welch([2.0, 2.0, 2.0], [1.0, 1.0, 1.0]).iloc[0]
    assert w["estimate"] == 1.0 and np.isnan(w["ci_low"]) and np.isnan(w["p"])
    assert w["note"].startswith("no variance")
    pr = stats.paired([3.0, 4.0, 5.0], [1.0, 2.0, 3.0]).iloc[0]
    assert pr["estimate"] == 2.0 and np.isnan(pr["ci_high"]) and pr["note"].startswith("no var")
    eq = stats.tost([1.0, 2.0], [1.0, 2.0], 0.5, paired_samples=True).iloc[0]
    assert eq["p"] == 0.0 and "no variance" in eq["note"] and np.isnan(eq["ci_low"])
    d = stats.describe(pd.DataFrame({"group": ["a"] * 3, "v": [6.0] * 3}), "v").iloc[0]
    assert d["estimate"] == 6.0 and np.isnan(d["ci_low"]) and d["note"].startswith("no variance")
    # with variance: unchanged, no note
    assert stats.welch([1.0, 2.0, 3.0], [1.0, 1.5, 1.0]).iloc[0]["note"] == ""


def test_anova_without_error_variance_is_not_estimable():
    d = planted_trials(0, within=1.0)
    d = d[d["group"] == "sham"].copy()
    # every rat: post = 0, pre = 1 exactly
    d["vte"] = (d["trial_type"] == "pre").astype(float)
    a = stats.anova_rm(d, "vte", ["trial_type"]).iloc[0]
    assert np.isnan(a["statistic"]) and np.isnan(a["p"])
    assert a["note"].startswith("not estimable: no error variance")


def test_anova_of_one_subject_says_so_and_warns_of_nothing():
    import warnings

    d = planted_trials(0, within=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(MissingData, match="at least two subjects, got 1"):
            stats.anova_rm(d[d["subject"] == 0], "vte", ["trial_type"])


# ----------------------------------------------------------------------------------------------
# format_estimate
# ----------------------------------------------------------------------------------------------

def test_format_estimate_of_ordinary_rows():
    row = dict(analysis="mixed model", term="g", estimate=13.111, ci_low=11.80, ci_high=14.42,
               ci_level=0.95, statistic=19.63, statistic_name="t", df=5978.0, p=3e-83,
               effect_size=1.13, effect_size_name="d", note="REML")
    assert stats.format_estimate(row) == "13.1 [95 % CI 11.8, 14.4], t(5978) = 19.6, p < 0.001"
    gee = dict(row, estimate=-1.4607, ci_low=-1.5498, ci_high=-1.3715, statistic=-34.4, df=18.0,
               p=7e-18, effect_size=0.232, effect_size_name="odds ratio",
               note="GEE, exchangeable, bias-reduced sandwich SE")
    assert stats.format_estimate(gee) == "OR 0.232 [95 % CI 0.212, 0.254], t(18) = -34.4, p < 0.001"
    f = dict(analysis="repeated-measures ANOVA", statistic=26.4, statistic_name="F", df=1.0,
             df_denom=9.0, p=0.0061, note="")
    assert stats.format_estimate(f) == "F(1, 9) = 26.4, p = 0.006"


def test_format_estimate_puts_the_caveat_next_to_the_number():
    # today's report: "OR 1.81e+10, p < 0.001", the CSV's separation note dropped
    t = stats.logistic_gee(separated_trials(), "correct ~ C(group, Treatment('lesion'))")
    text = stats.format_estimate(t.iloc[1])
    assert text.startswith("not estimable: quasi-complete separation") and "OR" not in text
    old = dict(estimate=23.6, ci_low=20.0, ci_high=27.0, ci_level=0.95, statistic=12.0,
               statistic_name="t", df=8.0, p=1e-5, effect_size_name="odds ratio",
               note="GEE, exchangeable, bias-reduced sandwich SE; did not converge")
    assert stats.format_estimate(old).endswith("p < 0.001 — did not converge")
    refit = stats.mixed_model(zero_variance_trials(), F_MIXED).set_index("term").loc[T_GROUP]
    text = stats.format_estimate(refit)
    assert text.startswith("1 [95 % CI ")
    assert "— mixed model degenerate: random-intercept variance at 0" in text
    assert "refitted as OLS, bias-reduced cluster-robust SE by subject" in text
    # namedtuples (DataFrame.itertuples) work too
    Row = namedtuple("Row", ["estimate", "ci_low", "ci_high", "ci_level", "statistic",
                             "statistic_name", "df", "p", "note"])
    assert stats.format_estimate(Row(1.5, 0.5, 2.5, 0.95, 3.2, "t", 17.6, 0.005, "")) == (
        "1.5 [95 % CI 0.5, 2.5], t(17.6) = 3.2, p = 0.005")
    assert stats.caveats("REML; fitted with powell; optimiser warning (x)") == (
        "optimiser warning (x)")
    assert stats.caveats(float("nan")) == ""
    assert math.isnan(stats.tidy([{}])["estimate"].iloc[0])
