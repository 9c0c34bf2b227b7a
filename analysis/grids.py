"""Measures of a grid study against its axes: dose-response curves, heat maps and slope fits.

A dataset of a protocol with ``[[grids]]`` has one subject coordinate per axis (``hippocampus``,
``beta``; ``docs/datasets.md``). For each numeric axis and each measure of :data:`MEASURES`
(those the trial table has), :func:`dose_response` gives the mean over rats of the per-rat mean
at each value of the axis with a bootstrap band over the rats (seeded), :func:`plot_dose_response`
draws it, :func:`plot_heatmap` draws a measure over two axes of one grid, and :func:`axis_fits`
fits the measure with the axis as a covariate — a linear mixed model with a random intercept per
rat, or for a binary measure a logistic GEE with rat as the cluster (:mod:`.stats`, with its
degenerate-fit rules) — one fit per axis, over the subjects that have a value of it (marginal
over a grid's other axes). ``vte pre − post`` is the serial reversal's VTE difference between
the trials before and after a rat found the reward's new place; its fit is the ``x:c`` term of
``vte ~ x * c`` (``c`` = 1 on pre trials), as a finding with ``covariate`` and ``levels``
(``analysis/findings.toml``). Each plotting function takes and returns ``fig, ax``.

Examples
--------
>>> table = dose_response(trials, "correct", "hippocampus")  # doctest: +SKIP
>>> fig, ax = plot_dose_response(table, "correct", "hippocampus")  # doctest: +SKIP
"""

from __future__ import annotations

# basic
from collections.abc import Sequence

# framework
import numpy as np
import pandas as pd
import xarray as xr

from . import figures, stats
from .data import MissingData
from .findings import axis_column, grid_axes, with_axes

__all__ = ["MEASURES", "PRE_POST", "BOOT_SEED", "numeric_axes", "per_rat_values",
           "dose_response", "plot_dose_response", "plot_heatmap", "axis_fits", "grid_measures"]

#: The measures drawn and fitted against each axis (those the trial table has, not all NaN).
MEASURES = ("correct", "vte", "steps", "path_length")
#: The serial reversal's pre − post VTE difference (per rat: mean VTE on pre minus post trials).
PRE_POST = "vte pre − post"
#: Seed of the bootstrap bands' generator (one generator per table, values in axis order).
BOOT_SEED = 0
#: Binary measures: fitted by a logistic GEE, the others by a linear mixed model.
_BINARY = ("correct", "reached_goal")


def numeric_axes(ds: xr.Dataset) -> list[str]:
    """The grid axes of ``ds`` whose coordinate is numeric (curves and fits need numbers)."""
    return [a for a in grid_axes(ds) if ds[a].dtype.kind in "fiub"]


def grid_measures(trials: pd.DataFrame) -> list[str]:
    """The measures of :data:`MEASURES` the trial table has, and :data:`PRE_POST` if it can."""
    out = [m for m in MEASURES if m in trials and trials[m].notna().any()]
    if "vte" in out and "trial_type" in trials and {"pre", "post"} <= set(trials["trial_type"]):
        out.append(PRE_POST)
    return out


def per_rat_values(trials: pd.DataFrame, measure: str, axis: str) -> pd.DataFrame:
    """One row per rat with a value of ``axis``: ``subject``, the axis, the measure's mean.

    :data:`PRE_POST` is the rat's mean ``vte`` on pre trials minus that on post trials (NaN
    for a rat without both).
    """
    col = axis_column(trials, axis)
    d = trials[trials[col].notna()]
    if d.empty:
        raise MissingData(f"no rat has a value of the grid axis {axis}")
    if measure == PRE_POST:
        m = d.pivot_table(index=["subject", col], columns="trial_type", values="vte",
                          aggfunc="mean")
        value = (m["pre"] if "pre" in m else np.nan) - (m["post"] if "post" in m else np.nan)
        out = value.rename(measure).reset_index()
    else:
        out = d.groupby(["subject", col], sort=True)[measure].mean(numeric_only=False)
        out = out.astype(float).rename(measure).reset_index()
    return out.rename(columns={col: axis})


def dose_response(trials: pd.DataFrame, measure: str, axis: str, *, level: float = 0.95,
                  n_boot: int = figures.N_BOOT, seed: int = BOOT_SEED) -> pd.DataFrame:
    """The measure at each value of the axis: mean over rats and its bootstrap band.

    Parameters
    ----------
    trials : pandas.DataFrame
        The trial table with a column ``axis`` (:func:`~.findings.with_axes`).
    measure : str
        A trial-table column, or :data:`PRE_POST`.
    axis : str
        A numeric grid axis.
    level : float, default=0.95
        Coverage of the band (percentile bootstrap over the rats at each value).
    n_boot : int, default=figures.N_BOOT
        Resamples.
    seed : int, default=BOOT_SEED
        Seed of the one generator the values draw from, in axis order.

    Returns
    -------
    pandas.DataFrame
        Columns ``axis``, ``measure``, ``mean``, ``ci_low``, ``ci_high``, ``n_rats`` and the
        axis's own column, one row per value (sorted).
    """
    rats = per_rat_values(trials, measure, axis)
    rng = np.random.default_rng(seed)
    rows = []
    for value, part in rats.groupby(axis, sort=True):
        v = part[measure].to_numpy(float)
        v = v[np.isfinite(v)]
        mean, lo, hi = figures.bootstrap_band(v[None, :] if v.size else np.full((1, 1), np.nan),
                                              level=level, n_boot=n_boot, rng=rng)
        rows.append({"axis": axis, "measure": measure, axis: float(value),
                     "mean": float(mean[0]), "ci_low": float(lo[0]), "ci_high": float(hi[0]),
                     "n_rats": int(v.size)})
    return pd.DataFrame(rows)


def plot_dose_response(table: pd.DataFrame, measure: str, axis: str, *, ax=None, fig=None,
                       label: str | None = None, color=None):
    """Draw :func:`dose_response`'s table: the mean at each value and its band.

    Returns
    -------
    (fig, ax)
    """
    fig, ax = figures._new(ax, fig, figures.SINGLE)
    x = table[axis].to_numpy(float)
    color = color or figures.palette(["grid"])["grid"]
    ax.fill_between(x, table["ci_low"], table["ci_high"], color=color, alpha=0.25, lw=0)
    ax.plot(x, table["mean"], "o-", color=color, label=label, ms=4)
    ax.set_xlabel(axis)
    ax.set_ylabel(measure)
    if measure == "correct":
        ax.set_ylim(-0.02, 1.02)
    if measure == PRE_POST:
        ax.axhline(0.0, color="0.5", lw=0.8, ls=":")
    return fig, ax


def plot_heatmap(trials: pd.DataFrame, measure: str, axes: Sequence[str], *, ax=None,
                 fig=None):
    """The mean over rats of the per-rat measure on a grid of two axes (rows: ``axes[0]``).

    Returns
    -------
    (fig, ax)
    """
    a, b = axes
    ca, cb = axis_column(trials, a), axis_column(trials, b)
    d = trials[trials[ca].notna() & trials[cb].notna()]
    if d.empty:
        raise MissingData(f"no rat has values of both {a} and {b}")
    rats = per_rat_values(d, measure, a).merge(
        d.groupby("subject")[cb].first().rename(b).reset_index(), on="subject")
    grid = rats.pivot_table(index=a, columns=b, values=measure, aggfunc="mean")
    fig, ax = figures._new(ax, fig, figures.SINGLE)
    image = ax.imshow(grid.to_numpy(float), origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(grid.shape[1]), [f"{v:g}" for v in grid.columns])
    ax.set_yticks(range(grid.shape[0]), [f"{v:g}" for v in grid.index])
    ax.set_xlabel(b)
    ax.set_ylabel(a)
    for (i, j), v in np.ndenumerate(grid.to_numpy(float)):
        if np.isfinite(v):
            ax.text(j, i, f"{v:.2g}", ha="center", va="center", fontsize=6, color="w")
    fig.colorbar(image, ax=ax, label=measure)
    return fig, ax


def axis_fits(trials: pd.DataFrame, measures: Sequence[str], axes: Sequence[str]
              ) -> pd.DataFrame:
    """Each measure with each axis as a covariate: the slope's row of the fit (Holm-adjusted).

    ``measure ~ x`` (``x`` the axis; term ``x``), for :data:`PRE_POST` ``vte ~ x * c`` on the
    pre and post trials (term ``x:c``): a logistic GEE for a binary measure (the estimate a log
    odds ratio per unit of the axis), else a linear mixed model, rat the cluster or random
    intercept. A fit the data cannot support gives the row its degenerate-fit note and NaN
    (:mod:`.stats`). Holm across every row of the table.
    """
    rows = []
    for axis in axes:
        col = axis_column(trials, axis)
        d = trials[trials[col].notna()].assign(x=lambda t, c=col: t[c].astype(float))
        for measure in measures:
            if measure == PRE_POST:
                part = d[d["trial_type"].isin(["pre", "post"])].assign(
                    c=lambda t: (t["trial_type"] == "pre").astype(int))
                table, term = stats.mixed_model(part, "vte ~ x * c"), "x:c"
            elif measure in _BINARY:
                table, term = stats.logistic_gee(d, f"{measure} ~ x"), "x"
            else:
                table, term = stats.mixed_model(d, f"{measure} ~ x"), "x"
            row = table[table["term"] == term].copy()
            row.insert(0, "axis", axis)
            row.insert(1, "measure", measure)
            rows.append(row)
    if not rows:
        raise MissingData("no numeric grid axis to fit")
    return stats.holm(pd.concat(rows, ignore_index=True))


def grid_figures(ds: xr.Dataset, trials: pd.DataFrame):
    """The report's figures of a grid dataset: ``(name, title, caption, fig)`` each.

    Per numeric axis one figure, a panel per measure (:func:`plot_dose_response`); per pair of
    numeric axes of one grid, one figure of heat maps (:func:`plot_heatmap`).
    """
    axes = numeric_axes(ds)
    t = with_axes(trials, ds)
    measures = grid_measures(t)
    out = []
    for axis in axes:
        fig, panels = figures._new(None, None, (2.6 * len(measures), 2.6), ncols=len(measures))
        for ax, measure in zip(np.atleast_1d(panels), measures, strict=True):
            plot_dose_response(dose_response(t, measure, axis), measure, axis, ax=ax, fig=fig)
        out.append((f"grid_{axis}", f"Measures against {axis}",
                    f"Per-rat mean of each measure against the grid axis {axis}: mean over rats "
                    f"at each value, {figures.N_BOOT} bootstrap resamples of the rats (seed "
                    f"{BOOT_SEED}), 95 % band.", fig))
    grids = [g for g in pd.unique(ds["grid"].values) if g] if "grid" in ds.coords else []
    for g in grids:
        mine = [a for a in axes if np.isfinite(ds[a].values[ds["grid"].values == g]).all()]
        for i, a in enumerate(mine):
            for b in mine[i + 1:]:
                sub = t[t["subject"].isin(ds["subject"].values[ds["grid"].values == g])]
                fig, panels = figures._new(None, None, (3.0 * len(measures), 2.6),
                                           ncols=len(measures))
                for ax, measure in zip(np.atleast_1d(panels), measures, strict=True):
                    plot_heatmap(sub, measure, (a, b), ax=ax, fig=fig)
                    ax.set_title(measure)
                out.append((f"grid_{g}_{a}_{b}", f"Grid {g}: {a} × {b}",
                            f"Mean over rats of the per-rat mean of each measure at each point "
                            f"of grid {g} ({a} by {b}).", fig))
    return out
