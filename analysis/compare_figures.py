"""Figures of a rats-vs-model comparison (:mod:`hcvstr.analysis.compare`).

Each function takes optional ``ax=`` (a sequence of axes for the multi-panel ones) and ``fig=``
and returns ``(fig, ax)``, in the print style of :mod:`hcvstr.analysis.figures`:

* :func:`zidphi_histograms` — zIdPhi of both sources per group, with the VTE threshold;
* :func:`vte_since_switch` — proportion of VTE trials against trials since a switch: the rats'
  mean ± SEM over the band of the model's cohorts of the rats' size;
* :func:`paired_contrast` — each subject's two means (e.g. pre and post) joined by a line, by
  source and group;
* :func:`forest` — each side's contrast, and the difference model − rats with its 90 % interval
  inside the equivalence band;
* :func:`choice_paths` — one choice-point pass from each source (the trial at the 90th
  percentile of its zIdPhi), in the dataset's own units.

:func:`write_all` draws them for a :class:`~hcvstr.analysis.compare.Comparison`.
"""

from __future__ import annotations

# basic
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

# framework
import numpy as np
import pandas as pd
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from . import figures as F
from .data import MissingData, has_trajectories, world_of
from .measures import VTE_THRESHOLD, choice_zone, trajectory

__all__ = ["SOURCE_COLOURS", "zidphi_histograms", "vte_since_switch", "paired_contrast",
           "forest", "choice_paths", "write_all"]

#: The two sources' colours (colour-blind palette: rats dark, model light).
SOURCE_COLOURS = {"rats": "#0173b2", "model": "#de8f05"}


def _panels(ax, fig, n: int, height: float = 2.4):
    if ax is None:
        fig, axes = F._new(None, fig, (min(2.3 * n + 1.2, 7.0), height), ncols=n)
        return fig, list(np.atleast_1d(axes))
    axes = list(np.atleast_1d(ax))
    fig, _ = F._new(axes, fig, None)
    return fig, axes


def _groups(trials: pd.DataFrame) -> list[str]:
    return pd.unique(trials["group"]).tolist()


def zidphi_histograms(trials: pd.DataFrame, *, threshold: float = VTE_THRESHOLD,
                      ax: Sequence[Axes] | Axes | None = None, fig: Figure | None = None
                      ) -> tuple[Figure, list[Axes]]:
    """The rats' and the model's zIdPhi, one panel per group, with the VTE threshold.

    Parameters
    ----------
    trials : pandas.DataFrame
        Both sources' trial tables concatenated (``source``, ``group``, ``zidphi``).
    threshold : float
        The VTE threshold drawn (the comparison's).
    """
    d = trials[np.isfinite(trials["zidphi"].to_numpy(float))]
    if d.empty:
        raise MissingData("no zIdPhi in either source")
    groups = _groups(d)
    bins = np.histogram_bin_edges(d["zidphi"], bins=20)
    with F.print_style():
        fig, axes = _panels(ax, fig, len(groups))
        for a, g in zip(axes, groups, strict=False):
            for s, colour in SOURCE_COLOURS.items():
                v = d.loc[(d["group"] == g) & (d["source"] == s), "zidphi"].to_numpy(float)
                if v.size:
                    a.hist(v, bins=bins, density=True, histtype="step", color=colour, lw=1.2,
                           label=f"{s} (n = {v.size})")
            a.axvline(threshold, color="0.2", ls="--", lw=0.8)
            a.text(threshold, 1.0, f" VTE > {threshold:g}", transform=a.get_xaxis_transform(),
                   va="top", fontsize=6.5)
            a.set_title(str(g))
            a.set_xlabel("zIdPhi")
            a.legend(loc="upper right", fontsize=6)
        axes[0].set_ylabel("density")
    return fig, axes


def _by_trial(d: pd.DataFrame, max_trials: int) -> pd.DataFrame:
    """Per subject (columns) the proportion of VTE trials at each trial since a switch (rows)."""
    d = d[np.isfinite(d["zidphi"].to_numpy(float)) & d["trials_since_switch"].notna()]
    d = d[d["trials_since_switch"] < max_trials]
    table = (d.assign(v=d["vte_behav"].astype(float))
             .groupby(["trials_since_switch", "subject"])["v"].mean().unstack())
    return table.reindex(np.arange(max_trials, dtype=float))


def vte_since_switch(trials: pd.DataFrame, *, max_trials: int = 20, n_cohorts: int = 1000,
                     rng: np.random.Generator | None = None,
                     ax: Sequence[Axes] | Axes | None = None, fig: Figure | None = None
                     ) -> tuple[Figure, list[Axes]]:
    """Proportion of behavioural VTE trials against trials since a goal switch.

    The rats: mean ± SEM over rats at each trial since the switch. The model: its mean over
    subjects, and a band holding the central 95 % of the means of ``n_cohorts`` model cohorts
    of the rats' size (drawn with replacement by ``rng``), i.e. where a cohort of that many
    model rats would fall.

    Parameters
    ----------
    trials : pandas.DataFrame
        Both sources' trial tables (``source``, ``group``, ``subject``, ``trials_since_switch``,
        ``zidphi``, ``vte_behav``).
    max_trials : int
        Trials after the switch drawn.
    n_cohorts : int
        Model cohorts of the band.
    rng : numpy.random.Generator, optional
        Default ``default_rng(0)``.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    if "trials_since_switch" not in trials or not trials["trials_since_switch"].notna().any():
        raise MissingData("no goal switch in the datasets, so no trials since a switch")
    groups = _groups(trials)
    with F.print_style():
        fig, axes = _panels(ax, fig, len(groups))
        for a, g in zip(axes, groups, strict=False):
            rats = _by_trial(trials[(trials["source"] == "rats") & (trials["group"] == g)],
                             max_trials)
            model = _by_trial(trials[(trials["source"] == "model") & (trials["group"] == g)],
                              max_trials)
            x = rats.index.to_numpy() + 1
            n_rats = max(rats.shape[1], 1)
            m = model.to_numpy(float)
            if m.shape[1] >= 1:
                idx = rng.integers(0, m.shape[1], size=(n_cohorts, n_rats))
                with np.errstate(all="ignore"):
                    import warnings

                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", RuntimeWarning)
                        cohorts = np.nanmean(m[:, idx], axis=2)        # (points, cohorts)
                        lo = np.nanpercentile(cohorts, 2.5, axis=1)
                        hi = np.nanpercentile(cohorts, 97.5, axis=1)
                        mean = np.nanmean(m, axis=1)
                c = SOURCE_COLOURS["model"]
                a.fill_between(x, lo, hi, color=c, alpha=0.3, lw=0,
                               label="model: 95 % of cohorts\nof the rats' size")
                a.plot(x, mean, color=c, lw=1.0, label="model mean")
            r = rats.to_numpy(float)
            with np.errstate(all="ignore"):
                import warnings

                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    rm = np.nanmean(r, axis=1)
                    k = np.isfinite(r).sum(axis=1)
                    sem = np.nanstd(r, axis=1, ddof=1) / np.sqrt(k)
            a.errorbar(x, rm, yerr=np.where(k > 1, sem, np.nan), fmt="o-", ms=2.5, lw=0.9,
                       capsize=1.5, color=SOURCE_COLOURS["rats"], label="rats: mean ± SEM")
            a.set_ylim(-0.02, 1.02)
            a.set_title(f"{g} (rats n = {rats.shape[1]})")
            a.set_xlabel("trials since the switch")
        axes[0].set_ylabel("proportion VTE trials")
        F._legend(axes[-1])
    return fig, axes


def paired_contrast(per_subject: pd.DataFrame, *, contrast: str = "discovery",
                    levels: tuple[str, str] = ("pre", "post"),
                    ax: Sequence[Axes] | Axes | None = None, fig: Figure | None = None
                    ) -> tuple[Figure, list[Axes]]:
    """Each subject's mean zIdPhi on the two levels, joined by a line, by source and group.

    Parameters
    ----------
    per_subject : pandas.DataFrame
        :attr:`~hcvstr.analysis.compare.Comparison.per_subject` (``source``, ``contrast``,
        ``group``, ``first``, ``second``).
    contrast : str
        Which contrast's rows to draw.
    levels : (str, str)
        The names of ``first`` and ``second`` on the axis.
    """
    d = per_subject[(per_subject["contrast"] == contrast)].dropna(subset=["effect"])
    if d.empty:
        raise MissingData(f"no subject with both levels of the {contrast} contrast")
    groups = _groups(d)
    with F.print_style():
        fig, axes = _panels(ax, fig, len(groups))
        for a, g in zip(axes, groups, strict=False):
            ticks, names = [], []
            for i, (s, colour) in enumerate(SOURCE_COLOURS.items()):
                v = d[(d["group"] == g) & (d["source"] == s)]
                x0 = 3 * i
                for r in v.itertuples():
                    a.plot([x0, x0 + 1], [r.first, r.second], "-o", color=colour, alpha=0.35,
                           lw=0.6, ms=2)
                if len(v):
                    a.plot([x0, x0 + 1], [v["first"].mean(), v["second"].mean()], "-o",
                           color=colour, lw=2.0, ms=4, label=f"{s} (n = {len(v)})")
                ticks += [x0, x0 + 1]
                names += [f"{levels[0]}\n{s}", f"{levels[1]}\n{s}"]
            a.axhline(0, color="0.7", lw=0.6, zorder=0)
            a.set_xticks(ticks, names)
            a.set_xlim(-0.6, 4.6)
            a.set_title(str(g))
        axes[0].set_ylabel("mean zIdPhi per subject")
        F._legend(axes[-1])
    return fig, axes


def forest(contrasts: pd.DataFrame, *, margin: float, ax: Sequence[Axes] | None = None,
           fig: Figure | None = None) -> tuple[Figure, list[Axes]]:
    """Each side's contrast (95 % CI), and model − rats (90 % CI) inside the ±margin band.

    Parameters
    ----------
    contrasts : pandas.DataFrame
        :attr:`~hcvstr.analysis.compare.Comparison.contrasts`.
    margin : float
        The equivalence margin (shaded band around 0 in the right panel).

    A row that is not estimable is written as such, without a marker.
    """
    if contrasts.empty:
        raise MissingData("no contrast to draw")
    n = len(contrasts)
    with F.print_style():
        if ax is None:
            fig, axes = F._new(None, fig, (F.DOUBLE[0], 0.45 * n + 1.0), ncols=2)
            axes = list(axes)
        else:
            axes = list(ax)
            fig, _ = F._new(axes, fig, None)
        y = np.arange(n)[::-1]
        labels = [f"{r.label}, {r.group}" for r in contrasts.itertuples()]
        left, right = axes[0], axes[1]
        for off, s in ((0.12, "rats"), (-0.12, "model")):
            est = contrasts[f"{s}_effect"].to_numpy(float)
            lo = contrasts[f"{s}_ci_low"].to_numpy(float)
            hi = contrasts[f"{s}_ci_high"].to_numpy(float)
            ok = np.isfinite(est)
            err = np.vstack([est - lo, hi - est])
            left.errorbar(est[ok], y[ok] + off, xerr=np.where(np.isfinite(err), err, 0)[:, ok],
                          fmt="o", ms=3, capsize=2, color=SOURCE_COLOURS[s], label=s)
        left.axvline(0, color="0.6", lw=0.6)
        left.set_yticks(y, labels)
        left.set_xlabel("contrast of zIdPhi (95 % CI)")
        left.legend(loc="best", fontsize=6)
        right.axvspan(-margin, margin, color="0.85", lw=0, label=f"equivalence ±{margin:g}")
        right.axvline(0, color="0.6", lw=0.6)
        for yi, r in zip(y, contrasts.itertuples(), strict=True):
            if np.isfinite(float(r.difference)):
                lo, hi = float(r.tost_ci_low), float(r.tost_ci_high)
                xerr = [[r.difference - lo], [hi - r.difference]] if np.isfinite(lo) else None
                right.errorbar([r.difference], [yi], xerr=xerr, fmt="s", ms=3.5, capsize=2,
                               color="0.15")
                right.text(1.02, yi, str(r.verdict), transform=right.get_yaxis_transform(),
                           va="center", fontsize=6.5)
            else:
                right.text(0, yi, "not estimable", ha="center", va="center", fontsize=6.5,
                           color="0.3")
        right.set_yticks(y, [""] * n)
        right.set_ylim(left.get_ylim())
        right.set_xlabel("model − rats (90 % CI)")
        right.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), fontsize=6)
    return fig, axes


def _path_pick(ds: xr.Dataset, t: pd.DataFrame, episodes: Sequence[int] | None = None,
               quantile: float = 0.9, nearest: int = 10) -> tuple[int, int, float]:
    """(subject position, episode, zIdPhi) of a clear VTE pass to draw.

    Among the ``nearest`` trials whose zIdPhi is closest to the ``quantile`` of the source's
    zIdPhi, the one with the fewest steps (or the shortest path): a pass with a high zIdPhi
    that a reader can follow.
    """
    d = t[np.isfinite(t["zidphi"].to_numpy(float))]
    if episodes is not None:
        d = d[d["episode"].isin(list(episodes))]
    if d.empty:
        raise MissingData("no path with zIdPhi to draw")
    target = float(np.quantile(d["zidphi"], quantile))
    near = d.iloc[np.argsort(np.abs(d["zidphi"].to_numpy(float) - target), kind="stable")
                  [:nearest]]
    length = next((c for c in ("steps", "path_length") if c in near
                   and np.isfinite(near[c].to_numpy(float)).all()), None)
    r = near.iloc[int(np.argmin(near[length].to_numpy(float)))] if length else near.iloc[0]
    subj = int(np.nonzero(ds["subject"].values.astype(int) == int(r["subject"]))[0][0])
    return subj, int(r["episode"]), float(r["zidphi"])


def _tracked_path(ds: xr.Dataset, subj: int, episode: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tracked samples (cm) of one trial of a dataset of ``hcvstr import``, and in-zone."""
    e = int(np.nonzero(ds["episode"].values.astype(int) == episode)[0][0])
    start = float(ds["trial_start"].values[subj, e])
    stop = float(ds["trial_stop"].values[subj, e])
    tt = ds["track_t"].values
    sel = (ds["track_subject"].values.astype(int) == subj) & (tt >= start) & (tt <= stop)
    if "track_session" in ds and "session" in ds:
        sel &= ds["track_session"].values.astype(int) == int(ds["session"].values[subj, e])
    inside = (ds["track_in_zone"].values[sel].astype(bool) if "track_in_zone" in ds
              else np.zeros(int(sel.sum()), bool))
    return ds["track_x"].values[sel], ds["track_y"].values[sel], inside


def _revisit_offsets(x: np.ndarray, y: np.ndarray, step: float = 0.1, most: int = 3
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Revisits of a cell shifted diagonally, so that a turn back stays visible.

    The k-th revisit moves by ``min(k, most) · step`` cells: the path stays in its corridor.
    """
    seen: dict[tuple[float, float], int] = {}
    k = np.empty(len(x))
    for i, cell in enumerate(zip(x.tolist(), y.tolist(), strict=True)):
        k[i] = seen.get(cell, 0)
        seen[cell] = int(k[i]) + 1
    k = np.minimum(k, most)
    return x + step * k, y + step * k


def choice_paths(datasets: Mapping[str, xr.Dataset], trials: Mapping[str, pd.DataFrame], *,
                 ax: Sequence[Axes] | None = None, fig: Figure | None = None
                 ) -> tuple[Figure, list[Axes]]:
    """One choice-point pass from each source, in the dataset's own units.

    For each source the trial whose zIdPhi is nearest the source's 90th percentile is drawn (a
    clear VTE pass): a model's grid path on its maze (cells; a revisit is shifted slightly so
    a turn back shows), a tracked rat's samples in cm (``track_x``, ``track_y`` of a dataset
    of ``hcvstr import``); the samples in the choice-point zone are dots.
    """
    sources = [s for s in SOURCE_COLOURS if s in datasets]
    with F.print_style():
        if ax is None:
            fig, axes = F._new(None, fig, (F.DOUBLE[0] * 0.8, 2.8), ncols=len(sources))
            axes = list(np.atleast_1d(axes))
        else:
            axes = list(np.atleast_1d(ax))
            fig, _ = F._new(axes, fig, None)
        for a, s in zip(axes, sources, strict=False):
            ds = datasets[s]
            colour = SOURCE_COLOURS[s]
            if "track_x" in ds and "trial_start" in ds:
                subj, episode, z = _path_pick(ds, trials[s])
                x, y, inside = _tracked_path(ds, subj, episode)
                a.plot(x, y, "-", color=colour, lw=0.9)
                a.plot(x[inside], y[inside], ".", color=colour, ms=2.5,
                       label="in the choice-point zone")
                half = 0.55 * max(np.ptp(x), np.ptp(y), 1.0)
                a.set_xlim(np.mean([x.min(), x.max()]) - half, np.mean([x.min(), x.max()]) + half)
                a.set_ylim(np.mean([y.min(), y.max()]) - half, np.mean([y.min(), y.max()]) + half)
                a.set_aspect("equal")
                a.set_xlabel("x (cm)")
                a.set_ylabel("y (cm)")
                a.invert_yaxis()
            elif has_trajectories(ds):
                rec = {int(e): i for i, e in enumerate(ds["recorded"].values.astype(int))}
                subj, episode, z = _path_pick(ds, trials[s], list(rec))
                world = world_of(ds)
                x, y = trajectory(ds, subj, rec[episode], world)
                F._draw_maze(a, world)
                inside = choice_zone(world)[y.astype(int), x.astype(int)]
                ox, oy = _revisit_offsets(x, y)
                a.plot(ox, oy, "-", color=colour, lw=1.2, zorder=3)
                a.plot(ox[inside], oy[inside], "o", color=colour, ms=3, zorder=4,
                       label="in the choice-point zone")
            else:
                raise MissingData(f"{s}: no recorded paths to draw")
            g = str(ds["group"].values[subj])
            a.set_title(f"{s}: {F.rat_name(g, ds['subject_in_group'].values[subj])}, trial "
                        f"{episode}, zIdPhi {z:.2f}", fontsize=7)
    return fig, axes


def write_all(c, out_dir: str | Path, *, progress: Callable[[str], None] | None = None
              ) -> tuple[list[tuple[str, str, str]], list[tuple[str, str]]]:
    """Draw and save every figure of a comparison; returns (made, skipped).

    ``made``: ``(title, "figures/<name>.png", caption)``; ``skipped``: ``(title, reason)`` for a
    figure whose data are missing.
    """
    say = progress or (lambda _line: None)
    p = c.params
    both = pd.concat([c.trials[s] for s in ("rats", "model")], ignore_index=True)
    rng = np.random.default_rng(p.seed)
    plans = [
        ("zidphi_by_source", "zIdPhi of both sources",
         f"zIdPhi per trial (z within {p.z_within}), per group; dashed: the VTE threshold "
         f"{p.vte_threshold:g}.", lambda: zidphi_histograms(both, threshold=p.vte_threshold)),
        ("vte_since_switch", "VTE after a switch",
         "Proportion of trials with zIdPhi above the threshold against trials since a goal "
         f"switch: rats mean ± SEM; model mean and the central 95 % of {p.n_cohorts} model "
         "cohorts of the rats' size.",
         lambda: vte_since_switch(both, max_trials=p.max_trials_since_switch,
                                  n_cohorts=p.n_cohorts, rng=rng)),
        ("paired_discovery", "Pre vs post discovery per subject",
         "Each subject's mean zIdPhi before and after it found the reward's place (thin lines), "
         "and the mean (thick), by source and group.",
         lambda: paired_contrast(c.per_subject, contrast="discovery", levels=("pre", "post"))),
        ("forest", "Contrasts and the equivalence band",
         f"Left: each source's mean contrast (95 % t CI). Right: model − rats with the TOST's "
         f"90 % CI; grey: the equivalence margin ±{p.margin:g}.",
         lambda: forest(c.contrasts, margin=p.margin)),
        ("choice_paths", "A choice-point pass from each source",
         "The recorded trial at the 90th percentile of each source's zIdPhi.",
         lambda: choice_paths(c.datasets, c.trials)),
    ]
    made, skipped = [], []
    for name, title, caption, draw in plans:
        if name == "paired_discovery" and "discovery" not in p.contrasts:
            continue
        try:
            fig, _ = draw()
        except MissingData as err:
            skipped.append((title, str(err)))
            say(f"figure skipped: {title} ({err})")
            continue
        F.save_figure(fig, out_dir, name)
        made.append((title, f"figures/{name}.png", caption))
        say(f"figure: figures/{name}.png")
    return made, skipped
