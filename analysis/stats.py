"""Statistics a reviewer asks for, each returning one tidy table.

Every function returns a :class:`pandas.DataFrame` with the columns of :data:`TIDY_COLUMNS`: the
analysis, the model term, its estimate with confidence interval, the test statistic with its name
and degrees of freedom, the p value, an effect size with its name, the numbers of subjects and
observations, and the model formula written out. The exact formulas are in ``docs/analysis.md``.

* :func:`mixed_model` — linear mixed model with a random intercept per subject (``MixedLM``),
  e.g. ``vte ~ group * trial_type + (1 | subject)``; t tests with between–within degrees of freedom;
* :func:`anova_rm` — repeated-measures ANOVA (``AnovaRM``) for balanced within-subject designs;
* :func:`logistic_gee` — logistic GEE (exchangeable within subject, bias-reduced sandwich SE)
  for correct / incorrect;
* :func:`holm` — Holm correction across a family of tests;
* :func:`welch`, :func:`paired`, :func:`tost` — two-sample, paired and equivalence (TOST) tests on
  per-rat values;
* learning-curve comparisons: :func:`final_path_length`, :func:`episodes_to_criterion`,
  :func:`compare_groups` (mean ± SD and 95 % CI over rats, Welch tests against a reference group).
"""

from __future__ import annotations

# basic
import math
import re
import warnings
from collections.abc import Mapping, Sequence

# framework
import numpy as np
import pandas as pd
import statsmodels.api as sm
import statsmodels.formula.api as smf
from scipy import stats as sps
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from statsmodels.stats.anova import AnovaRM
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.weightstats import ttost_ind, ttost_paired
from statsmodels.tools.sm_exceptions import ConvergenceWarning

# hcvstr
from hcvstr import ConfigError, GridWorld
from hcvstr.worlds import ACTION_SLOT, DX, DY

from .data import HINT_GROUPS, MissingData

__all__ = [
    "TIDY_COLUMNS",
    "tidy",
    "mixed_model",
    "anova_rm",
    "logistic_gee",
    "holm",
    "welch",
    "paired",
    "tost",
    "per_rat",
    "describe",
    "compare_groups",
    "final_path_length",
    "shortest_euclidean_path",
    "episodes_to_criterion",
]

#: Columns of every table this module returns.
TIDY_COLUMNS = ("analysis", "term", "estimate", "ci_low", "ci_high", "ci_level", "sd",
                "statistic", "statistic_name", "df", "df_denom", "p", "effect_size",
                "effect_size_name", "n_subjects", "n_obs", "formula", "note")


def tidy(rows: Sequence[Mapping]) -> pd.DataFrame:
    """Rows as a DataFrame with exactly :data:`TIDY_COLUMNS` (missing cells NaN or "")."""
    df = pd.DataFrame(list(rows))
    for c in TIDY_COLUMNS:
        if c not in df:
            df[c] = "" if c in ("statistic_name", "effect_size_name", "formula", "note",
                                "analysis", "term") else np.nan
    return df[list(TIDY_COLUMNS)].reset_index(drop=True)


def _t_interval(est: float, se: float, df: float, level: float) -> tuple[float, float]:
    q = sps.t.ppf(0.5 + level / 2, df) if np.isfinite(df) else sps.norm.ppf(0.5 + level / 2)
    return est - q * se, est + q * se


def _numeric(data: pd.DataFrame) -> pd.DataFrame:
    """Booleans as 0/1 so that they can be responses or regressors."""
    out = data.copy()
    for c in out.columns:
        if out[c].dtype == bool:
            out[c] = out[c].astype(int)
    return out


# ----------------------------------------------------------------------------------------------
# Models on trial-level data
# ----------------------------------------------------------------------------------------------

def _between_within_df(exog: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Between–within degrees of freedom of each fixed effect (SAS ``DDFM=BETWITHIN``).

    A column constant within every subject is a between-subject effect, with
    ``n_subjects - p_between`` df; the others get ``n_obs - n_subjects - p_within``.
    """
    codes, _ = pd.factorize(groups)
    n_g = codes.max() + 1
    within = np.zeros(exog.shape[1], dtype=bool)
    for j in range(exog.shape[1]):
        lo = np.full(n_g, np.inf)
        hi = np.full(n_g, -np.inf)
        np.minimum.at(lo, codes, exog[:, j])
        np.maximum.at(hi, codes, exog[:, j])
        within[j] = bool(np.any(hi - lo > 1e-12))
    df_b = n_g - (~within).sum()
    df_w = exog.shape[0] - n_g - within.sum()
    return np.where(within, df_w, df_b).astype(float)


def mixed_model(data: pd.DataFrame, formula: str, *, groups: str = "subject",
                reml: bool = True, ci_level: float = 0.95) -> pd.DataFrame:
    """Linear mixed model with a random intercept per subject.

    ``y_ij = x_ij'β + u_i + ε_ij``, ``u_i ~ N(0, σ²_u)``, ``ε_ij ~ N(0, σ²)``; fitted by REML
    (``statsmodels`` ``MixedLM``). Each fixed effect gets a t test with between–within degrees
    of freedom (a column constant within every subject is tested against ``n_subjects - p_b``
    df, the others against ``n_obs - n_subjects - p_w``), which keeps group effects honest with
    few rats.

    Parameters
    ----------
    data : pandas.DataFrame
        One row per trial.
    formula : str
        Fixed part in patsy syntax, e.g. ``"vte ~ C(group, Treatment('sham')) * trial_type"``.
    groups : str, default="subject"
        Column of the random-intercept grouping.
    reml : bool, default=True
        REML (True) or maximum likelihood.
    ci_level : float, default=0.95
        Confidence level of the intervals.

    Returns
    -------
    pandas.DataFrame
        :data:`TIDY_COLUMNS`, one row per fixed effect; ``effect_size`` is
        ``estimate / √(σ²_u + σ²)`` (a standardised mean difference).

    Examples
    --------
    >>> mixed_model(trials, "vte ~ group * trial_type")  # doctest: +SKIP
    """
    used = _formula_columns(data, formula) + [groups]
    d = _numeric(data[used].dropna())
    if d[groups].nunique() < 2:
        raise MissingData(f"a mixed model needs at least two subjects, got "
                          f"{d[groups].nunique()}: add subjects to the protocol's [cohort], "
                          "e.g. `subjects = 10`")
    model = smf.mixedlm(formula, d, groups=d[groups])
    res, caught, method = _fit_mixed(model, reml)
    note = ("REML" if reml else "ML") + (f"; fitted with {method}" if method else "")
    if not res.converged or any(issubclass(w.category, ConvergenceWarning) for w in caught):
        note += "; optimiser warning (random-intercept variance may be at 0)"
    names = model.exog_names
    dfs = _between_within_df(model.exog, d[groups].to_numpy())
    var_u = float(np.asarray(res.cov_re)[0, 0]) if np.size(res.cov_re) else 0.0
    total_sd = math.sqrt(max(var_u, 0.0) + float(res.scale))
    fe, se = res.fe_params, res.bse_fe
    rows = []
    for j, name in enumerate(names):
        est, s, df = float(fe[name]), float(se[name]), float(dfs[j])
        t = est / s if s > 0 else np.nan
        lo, hi = _t_interval(est, s, df, ci_level)
        rows.append(dict(analysis="mixed model", term=name, estimate=est, ci_low=lo, ci_high=hi,
                         ci_level=ci_level, statistic=t, statistic_name="t", df=df,
                         p=float(2 * sps.t.sf(abs(t), df)) if np.isfinite(t) else np.nan,
                         effect_size=est / total_sd if total_sd > 0 else np.nan,
                         effect_size_name="d = estimate / sqrt(var_subject + var_residual)",
                         n_subjects=int(d[groups].nunique()), n_obs=int(len(d)),
                         formula=f"{formula} + (1 | {groups})", note=note))
    return tidy(rows)


def _fit_mixed(model, reml: bool):
    """Fit, falling back to derivative-free optimisers when the gradient ones fail.

    Degenerate data (a condition whose values are all equal, a random-intercept variance at 0)
    can make the default BFGS/L-BFGS fits raise ``LinAlgError``; Powell's method then usually
    converges to the boundary solution.
    """
    last: Exception | None = None
    for method in (None, "powell", "nm"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                res = model.fit(reml=reml) if method is None else model.fit(reml=reml,
                                                                             method=[method])
            except (np.linalg.LinAlgError, ValueError) as err:
                last = err
                continue
            finite = np.all(np.isfinite(res.bse_fe))   # computed here: its warnings are caught
        if finite:
            return res, [w for w in caught if issubclass(w.category, ConvergenceWarning)], method
    why = last or "no finite standard errors"
    raise ValueError(f"the mixed model {model.formula!r} cannot be fitted ({why}); the data may "
                     "be degenerate (a condition with a single value)")


def _formula_columns(data: pd.DataFrame, formula: str) -> list[str]:
    """Columns of ``data`` named in ``formula`` (longest names first, whole words)."""
    names = sorted(data.columns.astype(str), key=len, reverse=True)
    found = [c for c in names if re.search(rf"(?<![\w.]){re.escape(c)}(?![\w])", formula)]
    if not found:
        raise ValueError(f"formula {formula!r} names no column of the data (columns: "
                         f"{', '.join(map(str, data.columns[:12]))}, …; e.g. 'vte ~ group')")
    return list(dict.fromkeys(found))


def logistic_gee(data: pd.DataFrame, formula: str, *, groups: str = "subject",
                 ci_level: float = 0.95) -> pd.DataFrame:
    """Logistic regression of a binary outcome by GEE, exchangeable within subject.

    ``logit P(y_ij = 1) = x_ij'β``, working correlation exchangeable within subject, sandwich
    covariance with the Mancl–DeRouen bias reduction (``cov_type="bias_reduced"``), and t tests
    on ``n_subjects - p`` df, because the sandwich is optimistic with few clusters.

    Parameters
    ----------
    data : pandas.DataFrame
        One row per trial; the response may be bool.
    formula : str
        E.g. ``"correct ~ C(group, Treatment('sham'))"``.
    groups : str, default="subject"
        Cluster column.
    ci_level : float, default=0.95
        Confidence level.

    Returns
    -------
    pandas.DataFrame
        :data:`TIDY_COLUMNS`; ``estimate`` is the log odds ratio, ``effect_size`` the odds ratio.
    """
    used = _formula_columns(data, formula) + [groups]
    d = _numeric(data[used].dropna())
    n_g = d[groups].nunique()
    model = smf.gee(formula, groups, d, family=sm.families.Binomial(),
                    cov_struct=sm.cov_struct.Exchangeable())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = model.fit(cov_type="bias_reduced")
    note = "GEE, exchangeable, bias-reduced sandwich SE"
    if any("converge" in str(w.message).lower() for w in caught):
        note += "; did not converge"
    if not np.all(np.isfinite(res.bse)) or np.any(np.abs(res.params) > 15):
        note += ("; quasi-complete separation (a condition with all trials correct or all "
                 "wrong): the log odds ratio is not estimable")
    df = float(max(n_g - len(res.params), 1))
    rows = []
    for name in model.exog_names:
        est, s = float(res.params[name]), float(res.bse[name])
        t = est / s if s > 0 else np.nan
        lo, hi = _t_interval(est, s, df, ci_level)
        rows.append(dict(analysis="logistic GEE", term=name, estimate=est, ci_low=lo, ci_high=hi,
                         ci_level=ci_level, statistic=t, statistic_name="t", df=df,
                         p=float(2 * sps.t.sf(abs(t), df)) if np.isfinite(t) else np.nan,
                         effect_size=math.exp(est) if abs(est) < 700 else np.inf,
                         effect_size_name="odds ratio", n_subjects=int(n_g), n_obs=int(len(d)),
                         formula=f"logit P({formula.split('~')[0].strip()} = 1) = "
                                 f"{formula.split('~', 1)[1].strip()}; clusters = {groups}",
                         note=note))
    return tidy(rows)


def anova_rm(data: pd.DataFrame, depvar: str, within: Sequence[str], *,
             subject: str = "subject") -> pd.DataFrame:
    """Repeated-measures ANOVA on subject means of a balanced within-subject design.

    Trials are first averaged per subject and cell; every subject must have every cell.

    Parameters
    ----------
    data : pandas.DataFrame
        One row per trial.
    depvar : str
        Response column.
    within : sequence of str
        Within-subject factors, e.g. ``["trial_type"]``.
    subject : str, default="subject"
        Subject column.

    Returns
    -------
    pandas.DataFrame
        :data:`TIDY_COLUMNS`, one row per effect; ``statistic`` is F with ``df`` and
        ``df_denom``; ``effect_size`` is partial η² = F·df / (F·df + df_denom).

    Raises
    ------
    MissingData
        When a subject lacks a cell (use :func:`mixed_model` for unbalanced data).
    """
    within = list(within)
    d = _numeric(data[[subject, depvar] + within].dropna())
    cells = d.groupby([subject] + within, observed=True)[depvar].mean().reset_index()
    n_cells = int(np.prod([d[w].nunique() for w in within]))
    counts = cells.groupby(subject).size()
    lacking = counts[counts < n_cells].index.tolist()
    if lacking:
        raise MissingData(f"AnovaRM needs every subject in every cell of {' × '.join(within)}; "
                          f"subjects {', '.join(map(str, lacking[:6]))} lack some: use "
                          "mixed_model for unbalanced data")
    keep = counts.index[counts == n_cells]
    cells = cells[cells[subject].isin(keep)]
    res = AnovaRM(cells, depvar, subject, within=within).fit()
    rows = []
    for term, r in res.anova_table.iterrows():
        f, df1, df2 = float(r["F Value"]), float(r["Num DF"]), float(r["Den DF"])
        rows.append(dict(analysis="repeated-measures ANOVA", term=str(term), statistic=f,
                         statistic_name="F", df=df1, df_denom=df2, p=float(r["Pr > F"]),
                         effect_size=f * df1 / (f * df1 + df2), effect_size_name="partial eta^2",
                         n_subjects=int(len(keep)), n_obs=int(len(cells)),
                         formula=(f"{depvar} ~ {' * '.join(within)} + "
                                  f"Error({subject}/({' * '.join(within)})); subject means")))
    return tidy(rows)


def holm(table: pd.DataFrame, *, p: str = "p", alpha: float = 0.05) -> pd.DataFrame:
    """Holm's step-down correction across the rows of a table (one family).

    Adds ``p_holm`` (adjusted p; NaN where ``p`` is NaN) and ``reject_holm`` (bool).
    """
    out = table.copy()
    ok = out[p].notna().to_numpy()
    adj = np.full(len(out), np.nan)
    rej = np.zeros(len(out), dtype=bool)
    if ok.any():
        r, a, _, _ = multipletests(out.loc[ok, p].astype(float), alpha=alpha, method="holm")
        adj[ok], rej[ok] = a, r
    out["p_holm"] = adj
    out["reject_holm"] = rej
    return out


# ----------------------------------------------------------------------------------------------
# Tests on per-rat values
# ----------------------------------------------------------------------------------------------

def _clean(v) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    return a[np.isfinite(a)]


def welch(x, y, *, term: str = "x - y", ci_level: float = 0.95) -> pd.DataFrame:
    """Welch's two-sample t test of ``mean(x) - mean(y)`` (per-rat values).

    ``effect_size`` is Hedges' g (pooled SD, small-sample corrected).
    """
    x, y = _clean(x), _clean(y)
    if len(x) < 2 or len(y) < 2:
        raise MissingData(f"a two-group test needs at least two rats per group, got {len(x)} and "
                          f"{len(y)}: add subjects to the protocol's [cohort], e.g. "
                          "`subjects = 10`")
    vx, vy = x.var(ddof=1) / len(x), y.var(ddof=1) / len(y)
    est, se = x.mean() - y.mean(), math.sqrt(vx + vy)
    df = (vx + vy) ** 2 / (vx ** 2 / (len(x) - 1) + vy ** 2 / (len(y) - 1)) if se > 0 else np.nan
    t = est / se if se > 0 else np.nan
    lo, hi = _t_interval(est, se, df, ci_level) if se > 0 else (est, est)
    return tidy([dict(analysis="Welch t test", term=term, estimate=est, ci_low=lo, ci_high=hi,
                      ci_level=ci_level, statistic=t, statistic_name="t", df=df,
                      p=float(2 * sps.t.sf(abs(t), df)) if np.isfinite(t) else np.nan,
                      effect_size=_hedges_g(x, y), effect_size_name="Hedges g",
                      n_subjects=len(x) + len(y), n_obs=len(x) + len(y),
                      formula="mean(x) - mean(y); Welch–Satterthwaite df")])


def _hedges_g(x: np.ndarray, y: np.ndarray) -> float:
    nx, ny = len(x), len(y)
    sp = math.sqrt(((nx - 1) * x.var(ddof=1) + (ny - 1) * y.var(ddof=1)) / (nx + ny - 2))
    if sp == 0:
        return np.nan
    return float((x.mean() - y.mean()) / sp * (1 - 3 / (4 * (nx + ny) - 9)))


def paired(x, y, *, term: str = "x - y", ci_level: float = 0.95) -> pd.DataFrame:
    """Paired t test of ``mean(x - y)`` over rats (pairs with a NaN are dropped).

    ``effect_size`` is Cohen's d_z = mean(x − y) / SD(x − y).
    """
    d = np.asarray(x, float) - np.asarray(y, float)
    d = d[np.isfinite(d)]
    if len(d) < 2:
        raise MissingData(f"a paired test needs at least two rats with both conditions, got "
                          f"{len(d)}")
    est, sd = d.mean(), d.std(ddof=1)
    se, df = sd / math.sqrt(len(d)), len(d) - 1.0
    t = est / se if se > 0 else np.nan
    lo, hi = _t_interval(est, se, df, ci_level) if se > 0 else (est, est)
    return tidy([dict(analysis="paired t test", term=term, estimate=est, ci_low=lo, ci_high=hi,
                      ci_level=ci_level, sd=sd, statistic=t, statistic_name="t", df=df,
                      p=float(2 * sps.t.sf(abs(t), df)) if np.isfinite(t) else np.nan,
                      effect_size=est / sd if sd > 0 else np.nan, effect_size_name="Cohen d_z",
                      n_subjects=len(d), n_obs=2 * len(d), formula="mean(x - y) over rats")])


def tost(x, y, margin: float, *, paired_samples: bool = False, term: str = "x - y",
         alpha: float = 0.05) -> pd.DataFrame:
    """Equivalence test (two one-sided t tests) of ``-margin < mean(x) - mean(y) < margin``.

    ``statsmodels`` ``ttost_ind`` (Welch) or ``ttost_paired``. The reported p is the larger of
    the two one-sided p values, the statistic and df those of that test, and the interval the
    ``1 - 2α`` (90 %) interval, which lies inside ``(-margin, margin)`` exactly when p < α.
    """
    if not margin > 0:
        raise ValueError(f"margin: expected a positive equivalence margin, got {margin!r} "
                         "(e.g. tost(x, y, 0.1))")
    level = 1 - 2 * alpha
    if paired_samples:
        base = paired(x, y, term=term, ci_level=level)
        d = np.asarray(x, float) - np.asarray(y, float)
        d = d[np.isfinite(d)]
        if np.std(d) == 0:
            p_val, t, df = (0.0 if abs(d.mean()) < margin else 1.0), np.nan, len(d) - 1.0
        else:
            p_val, lower, upper = ttost_paired(d, np.zeros_like(d), -margin, margin)
            t, df = (lower[0], lower[2]) if lower[1] >= upper[1] else (upper[0], upper[2])
    else:
        base = welch(x, y, term=term, ci_level=level)
        xc, yc = _clean(x), _clean(y)
        if xc.std() == 0 and yc.std() == 0:
            p_val, t, df = (0.0 if abs(xc.mean() - yc.mean()) < margin else 1.0), np.nan, np.nan
        else:
            p_val, lower, upper = ttost_ind(xc, yc, -margin, margin, usevar="unequal")
            t, df = (lower[0], lower[2]) if lower[1] >= upper[1] else (upper[0], upper[2])
    out = base.copy()
    out["analysis"] = "TOST equivalence (" + ("paired" if paired_samples else "Welch") + ")"
    out["statistic"], out["df"], out["p"] = float(t), float(df), float(p_val)
    out["formula"] = f"-{margin:g} < {base['formula'].iloc[0].split(';')[0]} < {margin:g}"
    out["note"] = f"margin ±{margin:g}; interval at {level:.0%}"
    return out


# ----------------------------------------------------------------------------------------------
# Per-rat summaries and learning-curve comparisons
# ----------------------------------------------------------------------------------------------

def per_rat(trials: pd.DataFrame, value: str, *, by: str = "group",
            summary: str = "mean") -> pd.DataFrame:
    """One value per rat: the ``summary`` (``"mean"`` or ``"sd"``) of ``value`` over its trials.

    Returns columns ``subject``, ``by`` and ``value``.
    """
    if summary not in ("mean", "sd"):
        raise ValueError(f"summary: expected 'mean' or 'sd', got {summary!r} (e.g. summary='sd')")
    g = trials.assign(**{value: trials[value].astype(float)}).groupby(["subject", by])[value]
    out = g.mean() if summary == "mean" else g.std(ddof=1)
    return out.reset_index()


def describe(rats: pd.DataFrame, value: str, *, by: str = "group",
             ci_level: float = 0.95) -> pd.DataFrame:
    """Mean, SD and t-based confidence interval of a per-rat value in each group."""
    rows = []
    for g, v in rats.groupby(by, sort=False)[value]:
        v = _clean(v)
        n = len(v)
        m = float(v.mean()) if n else np.nan
        sd = float(v.std(ddof=1)) if n > 1 else np.nan
        lo, hi = _t_interval(m, sd / math.sqrt(n), n - 1, ci_level) if n > 1 else (np.nan, np.nan)
        rows.append(dict(analysis="describe", term=f"{value} [{g}]", estimate=m, ci_low=lo,
                         ci_high=hi, ci_level=ci_level, sd=sd, n_subjects=n, n_obs=n,
                         formula=f"mean ± SD over rats of {value}; t interval"))
    return tidy(rows)


def compare_groups(rats: pd.DataFrame, value: str, *, by: str = "group",
                   reference: str | None = None, ci_level: float = 0.95) -> pd.DataFrame:
    """Describe each group and test each against a reference group (Welch, Holm-corrected).

    Parameters
    ----------
    rats : pandas.DataFrame
        One row per rat (:func:`per_rat`).
    value : str
        The per-rat value.
    by : str, default="group"
        Grouping column (``"group"`` or ``"algorithm"``).
    reference : str, optional
        The group the others are compared with (default: the first).

    Returns
    -------
    pandas.DataFrame
        :data:`TIDY_COLUMNS` plus ``p_holm`` and ``reject_holm``: the ``describe`` rows, then one
        Welch row per other group (``term = "<group> - <reference>"``).

    Raises
    ------
    MissingData
        With one group only.
    """
    groups = list(dict.fromkeys(rats[by]))
    if len(groups) < 2:
        raise MissingData(f"only one {by} ({groups[0] if groups else 'none'}), nothing to "
                          f"compare: {HINT_GROUPS}")
    reference = groups[0] if reference is None else reference
    if reference not in groups:
        raise ValueError(f"reference: expected one of {', '.join(map(str, groups))}, got "
                         f"{reference!r} (e.g. reference={groups[0]!r})")
    desc = describe(rats, value, by=by, ci_level=ci_level)
    ref = rats.loc[rats[by] == reference, value]
    tests = [welch(rats.loc[rats[by] == g, value], ref, term=f"{g} - {reference}",
                   ci_level=ci_level) for g in groups if g != reference]
    tests = holm(pd.concat(tests, ignore_index=True))
    tests["formula"] = f"mean {value}: group - {reference}; Welch; Holm across groups"
    desc["p_holm"], desc["reject_holm"] = np.nan, False
    return pd.concat([desc, tests], ignore_index=True)


def final_path_length(trials: pd.DataFrame, *, by: str = "group", last_fraction: float = 0.1,
                      reference: str | None = None) -> pd.DataFrame:
    """Final path length: per-rat mean over the last ``last_fraction`` of episodes, by group.

    Mean ± SD and 95 % CI over rats per group, and Welch tests against ``reference`` with Holm
    correction (:func:`compare_groups`). With one group only the ``describe`` rows are returned.
    """
    if not 0 < last_fraction <= 1:
        raise ValueError(f"last_fraction: expected a fraction in (0, 1], got {last_fraction!r} "
                         "(e.g. last_fraction=0.1)")
    n = trials["episode"].nunique()
    first = trials["episode"].max() - max(1, round(n * last_fraction)) + 1
    rats = per_rat(trials[trials["episode"] >= first], "path_length", by=by)
    try:
        out = compare_groups(rats, "path_length", by=by, reference=reference)
    except MissingData:
        out = describe(rats, "path_length", by=by)
    out["note"] = f"episodes {first}–{trials['episode'].max()} (last {last_fraction:.0%})"
    return out


def shortest_euclidean_path(world: GridWorld, start: str | int, goal: str | int) -> float:
    """Shortest Euclidean path (1 per orthogonal move, √2 per diagonal) under the move rules.

    The reference of ``path_length``; :func:`hcvstr.worlds.shortest_path_length` counts moves.
    """
    nc = world.n_cells
    rows, cols, w = [], [], []
    for c in range(nc):
        for a in range(8):
            nxt = world.succ[c, ACTION_SLOT[a]]
            if world.choosable_cell[c, a] and 0 <= nxt < nc:
                rows.append(c)
                cols.append(int(nxt))
                w.append(math.sqrt(2) if DX[a] and DY[a] else 1.0)
    graph = csr_matrix((w, (rows, cols)), shape=(nc, nc))
    dist = dijkstra(graph, indices=world.cell(start))
    return float(dist[world.cell(goal)])


def episodes_to_criterion(trials: pd.DataFrame, *, measure: str = "path_length",
                          window: int = 10, threshold: float | None = None,
                          tolerance: float = 0.2, world: GridWorld | None = None) -> pd.DataFrame:
    """Trials each rat needed, in each reward block, to reach a learning criterion.

    The criterion is met at the first trial ``t`` of the block where the mean of ``measure``
    over trials ``t … t + window - 1`` is at most ``threshold`` (path length) or at least
    ``threshold`` (``correct``); the count is the number of trials before ``t``.

    Parameters
    ----------
    trials : pandas.DataFrame
        From :func:`hcvstr.analysis.measures.trial_table`.
    measure : {"path_length", "correct", "steps"}, default="path_length"
        What the criterion is on.
    window : int, default=10
        Trials in the moving window.
    threshold : float, optional
        Default for path length: ``(1 + tolerance)`` × the shortest path from start to goal in
        ``world`` (or, without a world, the shortest path any rat took to that goal); for
        ``correct``: 0.8.
    tolerance : float, default=0.2
        See ``threshold``.
    world : GridWorld, optional
        The maze, for the exact shortest path.

    Returns
    -------
    pandas.DataFrame
        One row per subject × block: ``subject``, ``group``, ``algorithm``, ``block``, ``goal``,
        ``threshold``, ``episodes_to_criterion`` and ``censored`` (criterion never met; the
        count is then the block length, a lower bound).
    """
    higher_is_better = measure == "correct"
    rows = []
    best: dict[tuple[str, str], float] = {}
    if threshold is None and not higher_is_better:
        ok = trials[trials["reached_goal"]] if "reached_goal" in trials else trials
        for (start, goal), v in ok.groupby(["start", "goal"])[measure]:
            ref = np.nan
            if world is not None and measure == "path_length":
                try:
                    ref = shortest_euclidean_path(world, start, goal)
                except ConfigError:  # a goal that is not a place of this world
                    ref = np.nan
            best[(start, goal)] = ref if np.isfinite(ref) else float(v.min())
    for (s, b), blk in trials.sort_values("episode").groupby(["subject", "block"]):
        v = blk[measure].astype(float).to_numpy()
        if threshold is not None:
            thr = threshold
        elif higher_is_better:
            thr = 0.8
        else:
            thr = (1 + tolerance) * best.get((blk["start"].iloc[0], blk["goal"].iloc[0]), np.nan)
        means = pd.Series(v).rolling(window).mean().shift(-(window - 1)).to_numpy()
        hit = np.nonzero(means >= thr if higher_is_better else means <= thr)[0]
        rows.append(dict(subject=s, group=blk["group"].iloc[0],
                         algorithm=blk.get("algorithm", blk["group"]).iloc[0], block=b,
                         goal=blk["goal"].iloc[0], threshold=thr,
                         episodes_to_criterion=float(hit[0]) if hit.size else float(len(v)),
                         censored=not hit.size))
    return pd.DataFrame(rows)
