"""Each statistic recovers a planted effect and finds none where none is planted.

Rates over 40 seeds. Tolerance: a null is rejected in at most 6 of 40 seeds (15 %; at a true 5 %
rate, P(X ≥ 7) ≈ 0.014), a planted effect is found, with the right sign, in at least 34 of 40
(85 %). The seeds are fixed, so the outcome is deterministic.
"""

import math

import numpy as np
import pandas as pd
import pytest
from _analysis_data import TMAZE, planted_binary, planted_trials
from hcvstr.analysis import stats
from hcvstr.analysis.data import MissingData
from hcvstr.analysis.stats import TIDY_COLUMNS

from hcvstr import GridWorld

SEEDS = range(40)
MAX_FALSE = 6
MIN_FOUND = 34

F_MIXED = "vte ~ C(group, Treatment('lesion')) * C(trial_type, Treatment('post'))"
T_GROUP = "C(group, Treatment('lesion'))[T.sham]"
T_INTER = "C(group, Treatment('lesion'))[T.sham]:C(trial_type, Treatment('post'))[T.pre]"


def _found(row) -> bool:
    return bool(row["p"] < 0.05 and row["estimate"] > 0)


def _fit(seed, **effects):
    return stats.mixed_model(planted_trials(seed, **effects), F_MIXED).set_index("term")


@pytest.mark.slow
def test_mixed_model_finds_a_planted_interaction_and_group_effect():
    fits = [_fit(1000 + s, group=1.2, interaction=0.8) for s in SEEDS]
    assert sum(_found(f.loc[T_INTER]) for f in fits) >= MIN_FOUND
    assert sum(_found(f.loc[T_GROUP]) for f in fits) >= MIN_FOUND
    assert np.mean([f.loc[T_INTER, "estimate"] for f in fits]) == pytest.approx(0.8, abs=0.1)


@pytest.mark.slow
def test_mixed_model_finds_nothing_where_nothing_is_planted():
    fits = [_fit(s) for s in SEEDS]
    assert sum(f.loc[T_INTER, "p"] < 0.05 for f in fits) <= MAX_FALSE
    assert sum(f.loc[T_GROUP, "p"] < 0.05 for f in fits) <= MAX_FALSE


def test_mixed_model_table_is_tidy_with_between_within_df():
    t = stats.mixed_model(planted_trials(0), F_MIXED)
    assert list(t.columns) == list(TIDY_COLUMNS)
    row = t.set_index("term")
    # 16 rats; between-subject columns: intercept and group -> 16 - 2 = 14 df.
    assert row.loc[T_GROUP, "df"] == 14
    # 480 trials - 16 rats - 2 within-subject columns.
    assert row.loc[T_INTER, "df"] == 480 - 16 - 2
    assert (t["formula"] == F_MIXED + " + (1 | subject)").all()
    assert t["ci_low"].lt(t["estimate"]).all() and t["ci_high"].gt(t["estimate"]).all()


@pytest.mark.slow
def test_logistic_gee_recovers_a_planted_odds_ratio_and_no_false_one():
    f = "correct ~ C(group, Treatment('lesion'))"
    planted = [stats.logistic_gee(planted_binary(2000 + s, log_odds=1.0), f)
               .set_index("term").loc[T_GROUP] for s in SEEDS]
    assert sum(_found(r) for r in planted) >= MIN_FOUND
    assert np.mean([r["effect_size"] for r in planted]) == pytest.approx(math.e, rel=0.2)
    null = [stats.logistic_gee(planted_binary(s), f).set_index("term").loc[T_GROUP, "p"]
            for s in SEEDS]
    assert sum(p < 0.05 for p in null) <= MAX_FALSE


def test_anova_rm_within_effect_and_null():
    def p(seed, within):
        d = planted_trials(seed, within=within)
        return stats.anova_rm(d[d["group"] == "sham"], "vte", ["trial_type"])["p"].iloc[0]

    assert sum(p(3000 + s, 0.6) < 0.05 for s in SEEDS) >= MIN_FOUND
    assert sum(p(s, 0.0) < 0.05 for s in SEEDS) <= MAX_FALSE


def test_anova_rm_partial_eta_squared_and_unbalanced_data():
    d = planted_trials(1, within=1.0)
    t = stats.anova_rm(d, "vte", ["trial_type"])
    f, df1, df2 = t.loc[0, ["statistic", "df", "df_denom"]]
    assert (df1, df2) == (1, 15)
    assert t.loc[0, "effect_size"] == pytest.approx(f * df1 / (f * df1 + df2))
    with pytest.raises(MissingData, match="every subject in every cell"):
        stats.anova_rm(d[~((d["subject"] == 0) & (d["trial_type"] == "pre"))], "vte",
                       ["trial_type"])


def test_welch_and_tost_rates():
    rng = np.random.default_rng(7)
    found = null = equivalent = at_margin = 0
    for _ in SEEDS:
        x0, y = rng.normal(0, 1, 10), rng.normal(0, 1, 10)
        found += _found(stats.welch(x0 + 1.6, y).iloc[0])
        null += stats.welch(x0, y).iloc[0]["p"] < 0.05
        a, b = rng.normal(0, 0.3, 12), rng.normal(0, 0.3, 12)
        equivalent += stats.tost(a, b, 0.5).iloc[0]["p"] < 0.05
        at_margin += stats.tost(a + 0.5, b, 0.5).iloc[0]["p"] < 0.05  # true difference = margin
    assert found >= MIN_FOUND and null <= MAX_FALSE
    assert equivalent >= MIN_FOUND and at_margin <= MAX_FALSE


def test_paired_tost_and_welch_by_hand():
    x, y = np.array([1.0, 2.0, 3.0, 4.0]), np.array([2.0, 2.0, 2.0, 2.0])
    w = stats.welch(x, y).iloc[0]
    assert w["estimate"] == pytest.approx(0.5)
    se = math.sqrt(x.var(ddof=1) / 4)
    assert w["statistic"] == pytest.approx(0.5 / se)
    assert w["df"] == pytest.approx(3.0)
    pr = stats.paired(x, y).iloc[0]
    assert pr["estimate"] == pytest.approx(0.5) and pr["df"] == 3
    t = stats.tost(x, y, 10.0, paired_samples=True).iloc[0]
    assert t["p"] < 0.05 and t["ci_level"] == pytest.approx(0.9)


@pytest.mark.slow                      # a family-wise error rate over many simulated families
def test_holm_by_hand_and_family_wise_rate():
    t = stats.holm(pd.DataFrame({"p": [0.01, 0.04, 0.03, np.nan]}))
    assert np.allclose(t["p_holm"][:3], [0.03, 0.06, 0.06]) and np.isnan(t["p_holm"][3])
    assert t["reject_holm"].tolist() == [True, False, False, False]
    rng = np.random.default_rng(11)
    any_raw = any_holm = 0
    for _ in SEEDS:
        ps = pd.DataFrame({"p": [stats.welch(rng.normal(size=8), rng.normal(size=8))
                                 .iloc[0]["p"] for _ in range(5)]})
        any_raw += (ps["p"] < 0.05).any()
        any_holm += stats.holm(ps)["reject_holm"].any()
    assert any_holm <= MAX_FALSE and any_holm <= any_raw


def test_compare_groups_and_final_path_length():
    trials = pd.DataFrame({"subject": np.repeat(range(6), 10), "episode": np.tile(range(10), 6),
                           "group": np.repeat(["a"] * 3 + ["b"] * 3, 10),
                           "path_length": 10.0})
    trials.loc[trials["episode"] == 9, "path_length"] = np.repeat([7, 8, 9, 11, 12, 13], 1)
    t = stats.final_path_length(trials, last_fraction=0.1)
    d = t[t["analysis"] == "describe"].set_index("term")
    assert d.loc["path_length [a]", "estimate"] == 8 and d.loc["path_length [a]", "sd"] == 1
    half = 4.302652729911275 / math.sqrt(3)  # t(0.975, 2) · SD / √n
    assert d.loc["path_length [b]", "ci_low"] == pytest.approx(12 - half)
    w = t[t["analysis"] == "Welch t test"].iloc[0]
    assert w["term"] == "b - a" and w["estimate"] == 4 and w["p_holm"] == pytest.approx(w["p"])
    with pytest.raises(MissingData, match=r"\[\[groups\]\]"):
        stats.compare_groups(trials[trials["group"] == "a"].assign(v=1.0), "v")


def test_shortest_path_and_episodes_to_criterion():
    w = GridWorld(TMAZE)
    assert stats.shortest_euclidean_path(w, "S", "A") == 7.0  # no diagonal cuts the corners
    lengths = [30, 20, 9, 8, 7, 7, 7, 7, 7, 7, 7, 7, 7, 7]
    trials = pd.DataFrame({"subject": 0, "group": "g", "algorithm": "g", "block": 0,
                           "episode": range(len(lengths)), "start": "S", "goal": "A",
                           "reached_goal": True, "path_length": np.array(lengths, float)})
    c = stats.episodes_to_criterion(trials, window=3, world=w).iloc[0]
    # threshold 1.2 × 7 = 8.4; the first 3-trial window with mean ≤ 8.4 is trials 2–4
    # (0-based): 5 trials to criterion with the criterion run, 2 before it
    assert c["threshold"] == pytest.approx(8.4) and c["episodes_to_criterion"] == 5
    assert not c["censored"]
    before = stats.episodes_to_criterion(trials, window=3, world=w, include_window=False)
    assert before["episodes_to_criterion"].iloc[0] == 2
    never = stats.episodes_to_criterion(trials.assign(path_length=30.0), window=3, world=w)
    assert never["censored"].all() and never["episodes_to_criterion"].iloc[0] == len(lengths)


def test_holm_matches_statsmodels_bit_for_bit(monkeypatch):
    import gc

    from hcvstr.analysis.stats import _holm
    from statsmodels.stats.multitest import multipletests

    # statsmodels' multipletests runs a full gc.collect() per call: 250 of them took 102 s in a
    # test process that had run others (a big heap); the collection changes no number
    monkeypatch.setattr(gc, "collect", lambda *args: 0)

    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 7, 20):
        for _ in range(50):
            p = rng.random(n) ** rng.integers(1, 6)
            p[rng.integers(0, n)] = p[0]                     # ties
            reject, adjusted, _, _ = multipletests(p, alpha=0.05, method="holm")
            mine = _holm(p, 0.05)
            assert np.array_equal(mine[0], reject) and mine[1].tobytes() == adjusted.tobytes()


def test_fits_run_on_one_blas_thread_so_tables_do_not_depend_on_the_core_count(monkeypatch):
    """A fit's last digits depend on OpenBLAS's thread count (the GEE's sandwich LU solve);
    every fit runs on one thread, so a table is the same on any machine and in any process."""
    import statsmodels.genmod.generalized_estimating_equations as gee_mod
    from threadpoolctl import threadpool_info, threadpool_limits

    seen = []
    original = gee_mod.GEE.fit

    def spy(self, *args, **kwargs):
        seen.append({d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"})
        return original(self, *args, **kwargs)

    monkeypatch.setattr(gee_mod.GEE, "fit", spy)
    before = {d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"}
    f = "correct ~ C(group, Treatment('lesion'))"
    data = planted_binary(5, log_odds=1.0)
    tables = []
    for limit in (None, 2):             # the process's own limit (all cores), then 2 threads
        with threadpool_limits(limits=limit, user_api="blas"):
            tables.append(stats.logistic_gee(data, f))
    assert seen == [{1}, {1}]
    pd.testing.assert_frame_equal(tables[0], tables[1], check_exact=True)
    after = {d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"}
    assert after == before                                            # the limit is undone


def test_gee_bias_reduced_sandwich_in_woodbury_form_equals_statsmodels():
    """The p × p (Woodbury) solve of the Mancl–DeRouen correction is statsmodels' n_i × n_i one,
    to rounding, with unequal clusters and a numeric covariate; the estimates are the same fit."""
    from statsmodels.genmod import cov_struct, families
    from statsmodels.genmod.generalized_estimating_equations import GEE

    rng = np.random.default_rng(11)
    d = planted_binary(12, log_odds=0.8, n_trials=60)
    d = d.drop(index=rng.choice(len(d), 300, replace=False)).reset_index(drop=True)
    d["x"] = rng.normal(size=len(d))
    f = "correct ~ C(group, Treatment('lesion')) + x"
    fits = [cls.from_formula(f, "subject", d.assign(correct=d["correct"].astype(float)),
                             family=families.Binomial(), cov_struct=cov_struct.Exchangeable())
            .fit(cov_type="bias_reduced") for cls in (stats._GEE, GEE)]
    ours, theirs = fits
    assert np.array_equal(ours.params, theirs.params)
    np.testing.assert_allclose(ours.cov_params(), theirs.cov_params(), rtol=1e-10, atol=0)
    assert not np.allclose(ours.cov_params(), theirs.cov_robust, rtol=1e-3)  # the BC one
