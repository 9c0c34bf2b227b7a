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
  :func:`compare_groups` (mean ± SD and 95 % CI over rats, Welch tests against a reference group);
* :func:`format_estimate` — one row as text for a report, with its caveat next to the number.

Degenerate fits are detected here, in one place, so that every table obeys the same rule: a
number is printed only with an interval that means something.

* **Singular design** (every model): the column-equilibrated design matrix has a condition
  number above ``1/√ε`` (:data:`MAX_CONDITION`, ≈ 6.7·10⁷), the point at which least squares
  loses every significant digit. Every term is then *not estimable*.
* **Mixed model, variance on the boundary**: the REML random-intercept variance is below
  :data:`BOUNDARY_ICC` of the total variance (numerically zero; the likelihood's maximum lies on
  the edge of the parameter space, where its curvature, hence the standard errors, are not
  valid).
* **Mixed model, huge covariance**: a fixed effect's standard error exceeds
  :data:`SE_BOUND_FACTOR` times the largest one any random-intercept covariance could give.
  With ``V_i = σ²_tot((1-ρ)I + ρJ)`` and ``ρ ∈ [0, 1]``, the largest eigenvalue of ``V_i`` is at
  most ``m_max σ²_tot`` (``m_max`` the most trials of any subject), so
  ``Var(β̂_j) ≤ m_max σ²_tot [(X'X)⁻¹]_jj``: a bound in units of the data, hence scale-free as a
  ratio. A non-finite likelihood or standard error counts the same.

  A degenerate mixed model is refitted by **OLS with a cluster-robust covariance** on the same
  formula (the REML solution at σ²_u = 0 *is* OLS): the Mancl–DeRouen bias-reduced sandwich by
  subject, as in :func:`logistic_gee`, with t tests on ``n_subjects − p`` df. ``analysis`` then
  reads ``"cluster-robust OLS (mixed model degenerate)"`` and ``note`` says why.
* **Logistic GEE, quasi-complete separation**: a linear program (Konis 2007) looks for a
  direction ``b`` with ``(2y_i − 1) x_i'b ≥ 0`` for every trial and ``> 0`` for some; when one
  exists the maximum-likelihood odds ratio is infinite, and every term is *not estimable*
  (estimate, CI, statistic, p NaN; ``note`` names the cells whose trials all have one outcome).
* **Per-rat tests with no variance** (every rat the same value): the difference is exact but no
  t interval or p exists; ``ci_low``, ``ci_high``, ``statistic`` and ``p`` are NaN with the
  reason in ``note`` (TOST keeps its limiting p of 0 or 1 and says so). Repeated-measures ANOVA
  with no error variance gives NaN F and p.

A result that is not degenerate is computed exactly as before these rules.
"""

from __future__ import annotations

# basic
import functools
import math
import re
import warnings
from collections.abc import Mapping, Sequence

# framework
import numpy as np
import pandas as pd
import statsmodels.formula.api as smf
from scipy import stats as sps
from scipy.optimize import linprog
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from statsmodels.genmod import cov_struct, families
from statsmodels.genmod.generalized_estimating_equations import GEE
from statsmodels.stats.anova import AnovaRM
from statsmodels.stats.weightstats import ttost_ind, ttost_paired
from statsmodels.tools.sm_exceptions import ConvergenceWarning
from threadpoolctl import ThreadpoolController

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
    "binomial",
    "fisher",
    "per_rat",
    "describe",
    "compare_groups",
    "final_path_length",
    "shortest_euclidean_path",
    "episodes_to_criterion",
    "format_estimate",
    "caveats",
    "NOT_ESTIMABLE",
    "BOUNDARY_ICC",
    "SE_BOUND_FACTOR",
    "MAX_CONDITION",
]

#: Columns of every table this module returns.
TIDY_COLUMNS = ("analysis", "term", "estimate", "ci_low", "ci_high", "ci_level", "sd",
                "statistic", "statistic_name", "df", "df_denom", "p", "effect_size",
                "effect_size_name", "n_subjects", "n_obs", "formula", "note")


#: Start of ``note`` when a row's estimate, CI and p are NaN because the model cannot estimate them.
NOT_ESTIMABLE = "not estimable"
#: A random-intercept variance below this fraction of the total variance is on the boundary (0).
BOUNDARY_ICC = 1e-6
#: A standard error this many times its design-effect bound marks a degenerate covariance.
SE_BOUND_FACTOR = 10.0
#: Condition number of the column-equilibrated design above which it is singular (1/√ε).
MAX_CONDITION = 1 / math.sqrt(np.finfo(float).eps)
#: Words that start a caveat inside ``note`` (see :func:`caveats`).
_CAVEAT_WORDS = (NOT_ESTIMABLE, "mixed model degenerate", "refitted", "no variance",
                 "optimiser warning", "did not converge", "quasi-complete separation",
                 "the mixed model could not")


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


def _categorical(data: pd.DataFrame, formula: str) -> pd.DataFrame:
    """``data`` with each text column that ``formula`` wraps in ``C(…)`` as a pandas Categorical.

    The categories are the sorted distinct values, the levels patsy sorts them into itself, so
    the design matrix is the same; patsy then reads the codes instead of testing every one of
    60 000 values for missingness in Python (0.46 → 0.17 s for a mixed model of
    huang2024_static).
    """
    names = set(re.findall(r"C\(\s*(\w+)", formula))
    out = data
    for c in names & set(map(str, data.columns)):
        col = data[c]
        if col.dtype == object or pd.api.types.is_string_dtype(col.dtype):
            values = pd.unique(col).tolist()
            if all(isinstance(v, str) for v in values):
                if out is data:
                    out = data.copy()
                out[c] = pd.Categorical(col, categories=sorted(values))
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


#: The BLAS libraries numpy and scipy loaded (found once, at import).
_BLAS = ThreadpoolController()


def _one_blas_thread(fit):
    """Run a model fit with one BLAS thread, whatever the machine's core count.

    OpenBLAS splits some reductions among its threads, so a fit's last digits depend on how many
    there are (the logistic GEE's sandwich standard errors differ in the 15th digit between one
    and two threads), and by default that is the number of cores: a table would not reproduce
    bit for bit on another machine. One thread also costs less: the GEE and mixed model of
    ``huang2024_dynamic`` take 11 s of CPU instead of 18 s on two cores, with the same wall time
    (the threads mostly wait on each other at these sizes), and ``hcvstr analyze --jobs`` runs
    steps side by side anyway.
    """
    @functools.wraps(fit)
    def run(*args, **kwargs):
        with _BLAS.limit(limits=1, user_api="blas"):
            return fit(*args, **kwargs)
    return run


@_one_blas_thread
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
    model = smf.mixedlm(formula, _categorical(d, formula), groups=d[groups])
    codes = pd.factorize(d[groups])[0]
    singular = _singular_design(model.exog, model.exog_names)
    if singular:
        return _not_estimable("mixed model", model.exog_names, singular, ci_level=ci_level,
                              n_subjects=int(d[groups].nunique()), n_obs=int(len(d)),
                              formula=f"{formula} + (1 | {groups})")
    try:
        res, caught, method = _fit_mixed(model, reml)
    except ValueError as err:
        return _cluster_robust_ols(model.endog, model.exog, model.exog_names, codes, formula,
                                   groups, ci_level, why=f"the mixed model could not be fitted "
                                   f"({str(err).split(' (', 1)[-1].rstrip(')')})")
    why = _mixed_degenerate(res, model.exog, codes)
    if why:
        return _cluster_robust_ols(model.endog, model.exog, model.exog_names, codes, formula,
                                   groups, ci_level, why=f"mixed model degenerate: {why}")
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


def _singular_design(exog: np.ndarray, names: Sequence[str]) -> str:
    """Why the design matrix is singular, or ``""``.

    Columns are scaled to a maximum of 1 first (so the test is blind to units); the design is
    singular when a column is all zero or the condition number exceeds :data:`MAX_CONDITION`.
    """
    x = np.asarray(exog, float)
    top = np.abs(x).max(axis=0) if x.size else np.zeros(0)
    zero = [str(names[j]) for j in np.nonzero(top == 0)[0]]
    if zero:
        return (f"the design is singular: {', '.join(zero)} is zero on every trial (a "
                "condition with no trials)")
    sv = np.linalg.svd(x / top, compute_uv=False)
    cond = sv[0] / sv[-1] if sv[-1] > 0 else np.inf
    if not cond <= MAX_CONDITION:
        return (f"the design is singular (condition number {cond:.2g} > 1/√ε = "
                f"{MAX_CONDITION:.2g}): a combination of conditions has no trials, or two terms "
                "are the same")
    return ""


def _mixed_degenerate(res, exog: np.ndarray, codes: np.ndarray) -> str:
    """Why a fitted random-intercept model is degenerate, or ``""`` (module docstring rules)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        var_u = float(np.asarray(res.cov_re)[0, 0]) if np.size(res.cov_re) else 0.0
        scale, llf = float(res.scale), float(res.llf)
        se = np.asarray(res.bse_fe, float)
    total = max(var_u, 0.0) + scale
    why = []
    if var_u < BOUNDARY_ICC * total:
        why.append(f"random-intercept variance at 0 ({max(var_u, 0) / total:.1g} of the total, "
                   "on the boundary)")
    if not np.isfinite(llf):
        why.append("likelihood not finite")
    if not np.all(np.isfinite(se) & (se > 0)):
        why.append("an SE not finite")
    else:
        m_max = int(np.bincount(codes).max())
        x = np.asarray(exog, float)
        bound = np.sqrt(m_max * total * np.diag(np.linalg.inv(x.T @ x)))
        worst = float(np.max(se / bound))
        if worst > SE_BOUND_FACTOR:
            why.append(f"an SE {worst:.2g} × its design-effect bound")
    return ", ".join(why)


def _cluster_se(x: np.ndarray, resid: np.ndarray, codes: np.ndarray) -> np.ndarray:
    """Bias-reduced (Mancl–DeRouen) cluster-robust covariance of OLS estimates.

    ``A Σ_i X_i' (I − H_ii)⁻¹ r_i r_i' (I − H_ii)⁻ᵀ X_i A`` with ``A = (X'X)⁻¹``, the
    cluster's block of the hat matrix ``H_ii = X_i A X_i'``; by Woodbury,
    ``(I − H_ii)⁻¹ r_i = r_i + X_i (X'X − X_i'X_i)⁻¹ X_i' r_i`` (p × p solves only). A cluster
    that alone determines a direction of β (``X'X − X_i'X_i`` singular) gives NaN.
    """
    xtx = x.T @ x
    a = np.linalg.inv(xtx)
    meat = np.zeros_like(xtx)
    for i in range(int(codes.max()) + 1):
        xi, ri = x[codes == i], resid[codes == i]
        gi, xxi = xi.T @ ri, xi.T @ xi
        rest = xtx - xxi
        top = np.sqrt(np.abs(np.diag(rest)))
        if np.any(top == 0) or np.linalg.cond(rest / np.outer(top, top)) > MAX_CONDITION:
            return np.full(xtx.shape, np.nan)
        si = gi + xxi @ np.linalg.solve(rest, gi)
        meat += np.outer(si, si)
    return a @ meat @ a


def _cluster_robust_ols(y, exog, names: Sequence[str], codes: np.ndarray, formula: str,
                        groups: str, ci_level: float, *, why: str) -> pd.DataFrame:
    """OLS on the same formula with the bias-reduced cluster-robust covariance by subject.

    The refit of a degenerate :func:`mixed_model`; t tests on ``n_subjects − p`` df (as
    :func:`logistic_gee`); effect size ``estimate / residual SD``.
    """
    y, x = np.asarray(y, float), np.asarray(exog, float)
    n, k = x.shape
    n_g = int(codes.max()) + 1
    beta = np.linalg.lstsq(x, y, rcond=None)[0]
    resid = y - x @ beta
    sd = math.sqrt(float(resid @ resid) / max(n - k, 1))
    var = np.diag(_cluster_se(x, resid, codes))
    # rounding leaves ~√ε of the model-based SE where the cells of a term have no variance
    tiny = (1e-6 * sd) ** 2 * np.diag(np.linalg.inv(x.T @ x))
    se = np.where(var > tiny, np.sqrt(np.abs(var)), np.where(np.isnan(var), np.nan, 0.0))
    df = float(max(n_g - k, 1))
    note = (f"{why}; refitted as OLS, bias-reduced cluster-robust SE by {groups}, t on "
            f"n_subjects − p = {df:.0f} df")
    rows = []
    for j, name in enumerate(names):
        est, s = float(beta[j]), float(se[j])
        if not np.isfinite(s):
            rows.append(dict(analysis="cluster-robust OLS (mixed model degenerate)", term=name,
                             ci_level=ci_level, n_subjects=n_g, n_obs=n,
                             formula=f"{formula}; OLS, clusters = {groups}",
                             note=f"{NOT_ESTIMABLE}: {why}; and no cluster-robust SE either "
                                  f"(one {groups} alone determines a term, e.g. a group of one)"))
            continue
        if not s > 0:
            rows.append(dict(analysis="cluster-robust OLS (mixed model degenerate)", term=name,
                             estimate=est, ci_level=ci_level, n_subjects=n_g, n_obs=n,
                             formula=f"{formula}; OLS, clusters = {groups}",
                             note=f"no variance: every trial that determines this term has the "
                                  f"same value, so the estimate is exact and no interval or p "
                                  f"exists; {note}"))
            continue
        t = est / s
        lo, hi = _t_interval(est, s, df, ci_level)
        rows.append(dict(analysis="cluster-robust OLS (mixed model degenerate)", term=name,
                         estimate=est, ci_low=lo, ci_high=hi, ci_level=ci_level, statistic=t,
                         statistic_name="t", df=df, p=float(2 * sps.t.sf(abs(t), df)),
                         effect_size=est / sd if sd > 0 else np.nan,
                         effect_size_name="d = estimate / residual SD", n_subjects=n_g,
                         n_obs=n, formula=f"{formula}; OLS, clusters = {groups}", note=note))
    return tidy(rows)


def _not_estimable(analysis: str, names: Sequence[str], why: str, *, ci_level: float,
                   n_subjects: int, n_obs: int, formula: str) -> pd.DataFrame:
    """One row per term with estimate, CI, statistic and p NaN and ``note`` saying why."""
    return tidy([dict(analysis=analysis, term=name, ci_level=ci_level, n_subjects=n_subjects,
                      n_obs=n_obs, formula=formula, note=f"{NOT_ESTIMABLE}: {why}")
                 for name in names])


def _formula_columns(data: pd.DataFrame, formula: str) -> list[str]:
    """Columns of ``data`` named in ``formula`` (longest names first, whole words)."""
    names = sorted(data.columns.astype(str), key=len, reverse=True)
    found = [c for c in names if re.search(rf"(?<![\w.]){re.escape(c)}(?![\w])", formula)]
    if not found:
        raise ValueError(f"formula {formula!r} names no column of the data (columns: "
                         f"{', '.join(map(str, data.columns[:12]))}, …; e.g. 'vte ~ group')")
    return list(dict.fromkeys(found))


class _GEE(GEE):
    """statsmodels' GEE with the Mancl–DeRouen bias-reduced sandwich in Woodbury form.

    ``GEE._bc_covmat`` solves ``(I − H_ii) a_i = r_i`` with an n_i × n_i LU factorisation per
    cluster (1500 × 1500 for a rat of huang2024): O(n_i³). ``H_ii = D_i C (V_i⁻¹ D_i)'`` has rank
    p (``C`` the naive covariance), so ``(I − U W)⁻¹ r = r + U (I_p − W U)⁻¹ W r`` with
    ``U = D_i``, ``W = C (V_i⁻¹ D_i)'`` needs a p × p solve only: the same estimator, equal to
    statsmodels' to rounding (a test compares them); the GEE of ``huang2024_dynamic`` (40 rats ×
    1500 trials) takes 0.46 s of CPU instead of 5.0 s.
    """

    def _bc_covmat(self, cov_naive):
        cov_naive = cov_naive / self.scaling_factor
        scale = self.estimate_scale()
        bcm = 0
        for i in range(self.num_group):
            expval, lpr = self.cached_means[i]
            resid = self.endog_li[i] - expval
            dmat = self.mean_deriv(self.exog_li[i], lpr)
            sdev = np.sqrt(self.family.variance(expval))
            rslt = self.cov_struct.covariance_matrix_solve(expval, i, sdev, (dmat,))
            if rslt is None:
                return None
            w = cov_naive @ (rslt[0] / scale).T                      # p × n_i
            aresid = resid + dmat @ np.linalg.solve(np.eye(w.shape[0]) - w @ dmat, w @ resid)
            rslt = self.cov_struct.covariance_matrix_solve(expval, i, sdev, (aresid,))
            if rslt is None:
                return None
            f = self.weights_li[i] if self.weights is not None else 1.0
            srt = f * np.dot(dmat.T, rslt[0]) / scale
            bcm += np.outer(srt, srt)
        return np.dot(cov_naive, np.dot(bcm, cov_naive)) * self.scaling_factor


@_one_blas_thread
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
    model = _GEE.from_formula(formula, groups, _categorical(d, formula),
                              family=families.Binomial(), cov_struct=cov_struct.Exchangeable())
    gee_formula = (f"logit P({formula.split('~')[0].strip()} = 1) = "
                   f"{formula.split('~', 1)[1].strip()}; clusters = {groups}")
    why = _singular_design(model.exog, model.exog_names) or _separation(
        d, formula, np.asarray(model.exog, float), np.asarray(model.endog, float))
    if why:
        return _not_estimable("logistic GEE", model.exog_names, why, ci_level=ci_level,
                              n_subjects=int(n_g), n_obs=int(len(d)), formula=gee_formula)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = model.fit(cov_type="bias_reduced")
    note = "GEE, exchangeable, bias-reduced sandwich SE"
    if any("converge" in str(w.message).lower() for w in caught):
        note += "; did not converge"
    if not np.all(np.isfinite(res.bse)):
        return _not_estimable("logistic GEE", model.exog_names, "no finite sandwich standard "
                              f"error ({note.split('; ', 1)[-1]})", ci_level=ci_level,
                              n_subjects=int(n_g), n_obs=int(len(d)), formula=gee_formula)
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
                         formula=gee_formula, note=note))
    return tidy(rows)


def _separation(d: pd.DataFrame, formula: str, x: np.ndarray, y: np.ndarray) -> str:
    """Why a logistic model on ``(x, y)`` has no finite maximum-likelihood estimate, or ``""``.

    (Quasi-)complete separation exists when some ``b ≠ 0`` has ``s_i x_i'b ≥ 0`` for every
    trial, ``s_i = 2 y_i − 1``, with at least one strict inequality (Albert & Anderson 1984);
    the linear program of Konis (2007) maximises ``Σ_i s_i x_i'b`` under those constraints and
    ``|b_j| ≤ 1`` on the column-equilibrated design (distinct rows only). The trials with a
    positive margin are the ones the direction predicts perfectly; their cells are named.
    """
    s = 2 * (y > 0.5) - 1.0
    top = np.abs(x).max(axis=0)
    a = s[:, None] * (x / np.where(top > 0, top, 1.0))
    rows, inverse = np.unique(a, axis=0, return_inverse=True)
    res = linprog(-rows.sum(axis=0), A_ub=-rows, b_ub=np.zeros(len(rows)),
                  bounds=[(-1, 1)] * x.shape[1], method="highs")
    if res.status != 0 or -res.fun <= 1e-7 * len(rows):
        return ""
    margin = (rows @ res.x)[np.ravel(inverse)]
    hit = margin > 1e-9
    outcome = formula.split("~")[0].strip()
    rhs = [c for c in _formula_columns(d, formula.split("~", 1)[1])]
    cells = []
    for key, part in d[hit].groupby(rhs, sort=True) if rhs else [((), d[hit])]:
        key = key if isinstance(key, tuple) else (key,)
        where = ", ".join(f"{c} = {v}" for c, v in zip(rhs, key, strict=True))
        values = sorted(set(part[outcome].astype(int)))
        what = f"{outcome} = {values[0]}" if len(values) == 1 else f"{outcome} predicted"
        cells.append(f"all {len(part)} trials {what}" + (f" where {where}" if where else ""))
    shown = "; ".join(cells[:3]) + ("; …" if len(cells) > 3 else "")
    return (f"quasi-complete separation ({shown}): the odds ratio is infinite, so no log odds "
            "ratio, interval or p exists; compare per-rat proportions instead (e.g. stats.welch "
            "or stats.paired on stats.per_rat)")


@_one_blas_thread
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
    if len(keep) < 2:
        raise MissingData(f"AnovaRM needs at least two subjects, got {len(keep)}: add subjects "
                          "to the protocol's [cohort], e.g. `subjects = 10`")
    cells = cells[cells[subject].isin(keep)]
    with np.errstate(divide="ignore", invalid="ignore"):   # no error variance: NaN F and p
        res = AnovaRM(cells, depvar, subject, within=within).fit()
    rows = []
    for term, r in res.anova_table.iterrows():
        f, df1, df2 = float(r["F Value"]), float(r["Num DF"]), float(r["Den DF"])
        if not (np.isfinite(f) and df2 > 0
                and df2 / (f * df1 + df2) >= math.sqrt(np.finfo(float).eps)):
            rows.append(dict(analysis="repeated-measures ANOVA", term=str(term),
                             statistic_name="F", df=df1, df_denom=df2,
                             effect_size_name="partial eta^2", n_subjects=int(len(keep)),
                             n_obs=int(len(cells)),
                             formula=(f"{depvar} ~ {' * '.join(within)} + "
                                      f"Error({subject}/({' * '.join(within)})); subject means"),
                             note=f"{NOT_ESTIMABLE}: no error variance (every rat's "
                                  f"{depvar} differs between the cells by the same amount, "
                                  "or not at all), so F and p do not exist"))
            continue
        rows.append(dict(analysis="repeated-measures ANOVA", term=str(term), statistic=f,
                         statistic_name="F", df=df1, df_denom=df2, p=float(r["Pr > F"]),
                         effect_size=f * df1 / (f * df1 + df2), effect_size_name="partial eta^2",
                         n_subjects=int(len(keep)), n_obs=int(len(cells)),
                         formula=(f"{depvar} ~ {' * '.join(within)} + "
                                  f"Error({subject}/({' * '.join(within)})); subject means")))
    return tidy(rows)


def _holm(pvals: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """``(reject, p adjusted)`` of Holm's method: statsmodels' ``multipletests(method="holm")``.

    The same operations in the same order (so the same numbers bit for bit), without the
    ``gc.collect()`` statsmodels runs after each call: a full garbage collection of a
    process holding matplotlib figures, 0.05-0.2 s for a correction of three p values.
    """
    sortind = np.argsort(pvals)
    pvals = np.take(pvals, sortind)
    ntests = len(pvals)
    notreject = pvals > alpha / np.arange(ntests, 0, -1)
    nr_index = np.nonzero(notreject)[0]
    notreject[(len(pvals) if nr_index.size == 0 else np.min(nr_index)):] = True
    reject = ~notreject
    corrected = np.maximum.accumulate(pvals * np.arange(ntests, 0, -1))
    corrected[corrected > 1] = 1
    out_p, out_r = np.empty_like(corrected), np.empty_like(reject)
    out_p[sortind], out_r[sortind] = corrected, reject
    return out_r, out_p


def holm(table: pd.DataFrame, *, p: str = "p", alpha: float = 0.05) -> pd.DataFrame:
    """Holm's step-down correction across the rows of a table (one family).

    Adds ``p_holm`` (adjusted p; NaN where ``p`` is NaN) and ``reject_holm`` (bool).
    """
    out = table.copy()
    ok = out[p].notna().to_numpy()
    adj = np.full(len(out), np.nan)
    rej = np.zeros(len(out), dtype=bool)
    if ok.any():
        r, a = _holm(out.loc[ok, p].astype(float).to_numpy(), alpha)
        adj[ok], rej[ok] = a, r
    out["p_holm"] = adj
    out["reject_holm"] = rej
    return out


def caveats(note: object) -> str:
    """What a reader must see next to a row's number: ``note`` from its first caveat on.

    A caveat starts with one of the words the functions here write for a degenerate or doubtful
    fit (``"not estimable"``, ``"mixed model degenerate"``, ``"no variance"``,
    ``"optimiser warning"``, ``"did not converge"``, …); ``""`` when there is none.
    """
    parts = [p.strip() for p in str(note if isinstance(note, str) else "").split("; ")]
    for i, part in enumerate(parts):
        if part.lower().startswith(_CAVEAT_WORDS):
            return "; ".join(parts[i:])
    return ""


def _get(row, key: str, default=np.nan):
    if isinstance(row, Mapping) or hasattr(row, "get"):
        v = row.get(key, default)
    else:
        v = getattr(row, key, default)
    return default if v is None else v


def _num(v, digits: int) -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "–"
    return f"{v:.{digits}g}".replace("inf", "∞") if np.isfinite(v) else "–"


def format_estimate(row, *, digits: int = 3) -> str:
    """One tidy row as report text, with its caveat next to the number.

    ``"13.1 [95 % CI 11.8, 14.4], t(16) = 47.2, p < 0.001"``; odds ratios for the logistic GEE
    (``"OR 0.232 [95 % CI 0.212, 0.254], t(18) = -34.4, p < 0.001"``); F for ANOVA rows. A row
    whose estimate could not be made reads ``"not estimable: <reason>"``, and every other caveat
    of :func:`caveats` follows the number after an em dash, so that no number is shown without
    the reason to doubt it.

    Parameters
    ----------
    row : mapping, pandas.Series or namedtuple
        One row of a table of this module (``DataFrame.itertuples()`` rows work too).
    digits : int, default=3
        Significant digits.

    Returns
    -------
    str

    Examples
    --------
    >>> format_estimate(dict(analysis="Welch t test", estimate=1.5, ci_low=0.5, ci_high=2.5,
    ...                      ci_level=0.95, statistic=3.2, statistic_name="t", df=17.6,
    ...                      p=0.005, note=""))
    '1.5 [95 % CI 0.5, 2.5], t(17.6) = 3.2, p = 0.005'
    """
    note = str(_get(row, "note", "") or "")
    caveat = caveats(note)
    est, p = _get(row, "estimate"), _get(row, "p")
    stat_name = str(_get(row, "statistic_name", "") or "")
    finite = lambda v: isinstance(v, (int, float, np.number)) and np.isfinite(v)  # noqa: E731
    if not finite(est) and not finite(_get(row, "statistic")) and not finite(p):
        return caveat or note or "not estimable"
    parts = []
    level = _get(row, "ci_level")
    level = f"{float(level):.0%} CI ".replace("%", " %") if finite(level) else "CI "
    lo, hi = _get(row, "ci_low"), _get(row, "ci_high")
    if finite(est):
        odds = str(_get(row, "effect_size_name", "")) == "odds ratio"
        if odds:
            text = f"OR {_num(math.exp(est) if abs(est) < 700 else np.inf, digits)}"
            if finite(lo) and finite(hi):
                text += (f" [{level}{_num(math.exp(min(lo, 700)), digits)}, "
                         f"{_num(math.exp(min(hi, 700)), digits)}]")
        else:
            text = _num(est, digits)
            if finite(lo) and finite(hi):
                text += f" [{level}{_num(lo, digits)}, {_num(hi, digits)}]"
        parts.append(text)
    stat = _get(row, "statistic")
    if finite(stat) and stat_name:
        df, df2 = _get(row, "df"), _get(row, "df_denom")
        dfs = ", ".join(_num(v, 4) for v in (df, df2) if finite(v))
        parts.append(f"{stat_name}({dfs}) = {_num(stat, digits)}" if dfs
                     else f"{stat_name} = {_num(stat, digits)}")
    if finite(p):
        parts.append("p < 0.001" if p < 0.001 else f"p = {p:.3f}")
    text = ", ".join(parts)
    return f"{text} — {caveat}" if caveat else text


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
    lo, hi = _t_interval(est, se, df, ci_level) if se > 0 else (np.nan, np.nan)
    return tidy([dict(analysis="Welch t test", term=term, estimate=est, ci_low=lo, ci_high=hi,
                      ci_level=ci_level, statistic=t, statistic_name="t", df=df,
                      p=float(2 * sps.t.sf(abs(t), df)) if np.isfinite(t) else np.nan,
                      effect_size=_hedges_g(x, y), effect_size_name="Hedges g",
                      n_subjects=len(x) + len(y), n_obs=len(x) + len(y),
                      formula="mean(x) - mean(y); Welch–Satterthwaite df",
                      note="" if se > 0 else _NO_VARIANCE.format(who="rat in each group"))])


_NO_VARIANCE = ("no variance: every {who} has the same value, so the difference is exact and no "
                "t interval or p exists")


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
    lo, hi = _t_interval(est, se, df, ci_level) if se > 0 else (np.nan, np.nan)
    return tidy([dict(analysis="paired t test", term=term, estimate=est, ci_low=lo, ci_high=hi,
                      ci_level=ci_level, sd=sd, statistic=t, statistic_name="t", df=df,
                      p=float(2 * sps.t.sf(abs(t), df)) if np.isfinite(t) else np.nan,
                      effect_size=est / sd if sd > 0 else np.nan, effect_size_name="Cohen d_z",
                      n_subjects=len(d), n_obs=2 * len(d), formula="mean(x - y) over rats",
                      note="" if se > 0 else _NO_VARIANCE.format(who="rat's difference x − y"))])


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
        exact = np.std(d) == 0
        if exact:
            p_val, t, df = (0.0 if abs(d.mean()) < margin else 1.0), np.nan, len(d) - 1.0
        else:
            p_val, lower, upper = ttost_paired(d, np.zeros_like(d), -margin, margin)
            t, df = (lower[0], lower[2]) if lower[1] >= upper[1] else (upper[0], upper[2])
    else:
        base = welch(x, y, term=term, ci_level=level)
        xc, yc = _clean(x), _clean(y)
        exact = xc.std() == 0 and yc.std() == 0
        if exact:
            p_val, t, df = (0.0 if abs(xc.mean() - yc.mean()) < margin else 1.0), np.nan, np.nan
        else:
            p_val, lower, upper = ttost_ind(xc, yc, -margin, margin, usevar="unequal")
            t, df = (lower[0], lower[2]) if lower[1] >= upper[1] else (upper[0], upper[2])
    out = base.copy()
    out["analysis"] = "TOST equivalence (" + ("paired" if paired_samples else "Welch") + ")"
    out["statistic"], out["df"], out["p"] = float(t), float(df), float(p_val)
    out["formula"] = f"-{margin:g} < {base['formula'].iloc[0].split(';')[0]} < {margin:g}"
    out["note"] = f"margin ±{margin:g}; interval at {level:.0%}"
    if exact:
        out["note"] += ("; no variance: every rat has the same difference, so it is exact (no "
                        "interval) and p is the TOST's limit as the variance goes to 0 (0 inside "
                        "the margin, 1 outside)")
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
        ok = n > 1 and sd > 0
        lo, hi = _t_interval(m, sd / math.sqrt(n), n - 1, ci_level) if ok else (np.nan, np.nan)
        rows.append(dict(analysis="describe", term=f"{value} [{g}]", estimate=m, ci_low=lo,
                         ci_high=hi, ci_level=ci_level, sd=sd, n_subjects=n, n_obs=n,
                         formula=f"mean ± SD over rats of {value}; t interval",
                         note=("no variance: every rat has the same value, so no t interval "
                               "exists" if n > 1 and sd == 0 else "")))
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
    groups = pd.unique(rats[by]).tolist()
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
    window = f"episodes {first}–{trials['episode'].max()} (last {last_fraction:.0%})"
    out["note"] = [f"{window}; {n}" if n else window for n in out["note"].fillna("").astype(str)]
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
                          tolerance: float = 0.2, world: GridWorld | None = None,
                          include_window: bool = True) -> pd.DataFrame:
    """Trials each rat needed, in each reward block, to reach a learning criterion.

    The criterion is met at the first trial ``t`` (0-based within the block) where the mean of
    ``measure`` over trials ``t … t + window - 1`` is at most ``threshold`` (path length) or at
    least ``threshold`` (``correct``). The count is, as the rat literature counts trials to
    criterion, every trial up to and including the last one of that window, ``t + window``
    (at least ``window``); with ``include_window=False``, the trials before the window, ``t``.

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
    include_window : bool, default=True
        Count the criterion window's own trials (the run that meets the criterion is part of
        the learning, as in "trials to criterion, criterion run included"); False counts only
        the trials before it (the count of hcvstr 0.2).

    Returns
    -------
    pandas.DataFrame
        One row per subject × block: ``subject``, ``group``, ``algorithm``, ``block``, ``goal``,
        ``threshold``, ``episodes_to_criterion`` and ``censored`` (criterion never met; the
        count is then the block length, a lower bound).

    Examples
    --------
    A block of 8 trials, correct from its third on, with a window of 5 trials: the criterion
    run is trials 2–6 (0-based), so the count is 7 (2 before it with ``include_window=False``).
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
    # each subject × block's rows in episode order, as groupby would give them, read from
    # arrays (a groupby loop over 500 blocks built a DataFrame of every column per block)
    d = trials.sort_values("episode")
    values = d[measure].astype(float).to_numpy()
    group = d["group"].to_numpy()
    algorithm = d["algorithm"].to_numpy() if "algorithm" in d else group
    goal = d["goal"].to_numpy()
    start = d["start"].to_numpy() if "start" in d else None
    for (s, b), idx in sorted(d.groupby(["subject", "block"]).indices.items()):
        v = values[idx]
        first = idx[0]
        if threshold is not None:
            thr = threshold
        elif higher_is_better:
            thr = 0.8
        else:
            thr = (1 + tolerance) * best.get((start[first], goal[first]), np.nan)
        means = pd.Series(v).rolling(window).mean().shift(-(window - 1)).to_numpy()
        hit = np.nonzero(means >= thr if higher_is_better else means <= thr)[0]
        rows.append(dict(subject=s, group=group[first], algorithm=algorithm[first], block=b,
                         goal=goal[first], threshold=thr,
                         episodes_to_criterion=(float(hit[0] + (window if include_window
                                                                 else 0))
                                                if hit.size else float(len(v))),
                         censored=not hit.size))
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------------------------
# One binary outcome per rat: a proportion against chance, two groups' proportions
# ----------------------------------------------------------------------------------------------

def _binary(x) -> np.ndarray:
    v = _clean(x)
    if not np.isin(v, (0.0, 1.0)).all():
        raise ValueError("expected one 0/1 outcome per rat")
    return v


def _wilson(k: int, n: int, level: float) -> tuple[float, float]:
    z = float(sps.norm.ppf(0.5 + level / 2))
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def binomial(x, chance: float, *, term: str = "proportion - chance",
             ci_level: float = 0.95) -> pd.DataFrame:
    """Exact binomial test of the proportion of rats with outcome 1 against ``chance``.

    ``estimate`` is the proportion minus ``chance``, with the Clopper–Pearson interval shifted
    by ``chance``; ``p`` is the two-sided exact p (``scipy.stats.binomtest``); ``effect_size``
    the proportion itself.
    """
    v = _binary(x)
    n, k = len(v), int(v.sum())
    if n < 1:
        raise MissingData("a binomial test needs at least one rat")
    if not 0 < chance < 1:
        raise ValueError(f"chance: expected a proportion in (0, 1), got {chance!r}")
    res = sps.binomtest(k, n, chance)
    ci = res.proportion_ci(confidence_level=ci_level, method="exact")
    return tidy([dict(analysis="exact binomial test", term=term, estimate=k / n - chance,
                      ci_low=ci.low - chance, ci_high=ci.high - chance, ci_level=ci_level,
                      statistic=float(k), statistic_name="k", df=float(n), p=float(res.pvalue),
                      effect_size=k / n, effect_size_name="proportion", n_subjects=n, n_obs=n,
                      formula=f"k of n rats, H0: proportion = {chance:.4g}; Clopper-Pearson CI",
                      note="")])


def fisher(x, y, *, term: str = "proportion x - proportion y",
           ci_level: float = 0.95) -> pd.DataFrame:
    """Fisher's exact test of two groups' proportions of rats with outcome 1.

    ``estimate`` is the difference of the proportions with Newcombe's hybrid score interval
    (from the two Wilson intervals); ``p`` the two-sided exact p; ``effect_size`` the odds
    ratio (sample; infinite or 0 when a cell is empty).
    """
    a, b = _binary(x), _binary(y)
    if len(a) < 1 or len(b) < 1:
        raise MissingData(f"a two-group test needs at least one rat per group, got {len(a)} and "
                          f"{len(b)}")
    k1, n1, k2, n2 = int(a.sum()), len(a), int(b.sum()), len(b)
    odds, p = sps.fisher_exact([[k1, n1 - k1], [k2, n2 - k2]])
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = _wilson(k1, n1, ci_level)
    l2, u2 = _wilson(k2, n2, ci_level)
    d = p1 - p2
    lo = d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2)
    hi = d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2)
    return tidy([dict(analysis="Fisher exact test", term=term, estimate=d, ci_low=lo, ci_high=hi,
                      ci_level=ci_level, statistic=float(k1), statistic_name="k1",
                      df=np.nan, p=float(p), effect_size=float(odds), effect_size_name="odds ratio",
                      n_subjects=n1 + n2, n_obs=n1 + n2,
                      formula=f"{k1}/{n1} - {k2}/{n2} rats; Newcombe hybrid score CI", note="")])
