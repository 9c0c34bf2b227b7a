"""Figures for papers: learning curves, sweeps and certainty, VTE by group, mazes, theta sweeps.

Every function takes an optional ``ax`` (and ``fig``) and returns ``(fig, ax)``; two-panel
figures take and return a pair of axes. Figures are built on :class:`matplotlib.figure.Figure`
directly, never through ``pyplot``, so they render without a display (the Agg canvas) and leave
no global state behind. :data:`PRINT_STYLE` is the shared style (8 pt sans-serif, no top/right
spines, TrueType fonts in PDF, colour-blind palette); :func:`save_figure` writes PNG and PDF.

A function whose data are missing raises :class:`~hcvstr.analysis.data.MissingData` naming what to
add to the protocol.
"""

from __future__ import annotations

# basic
import contextlib
from collections.abc import Iterator, Sequence
from pathlib import Path

# framework
import matplotlib as mpl
import numpy as np
import pandas as pd
import seaborn as sns
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from scipy import stats as sps

# hcvstr
from hcvstr import ACTIONS, GridWorld, Mover

from .data import HINT_RECORD, MissingData, has_sweeps, has_trajectories, movers_of, world_of
from .measures import VTE_THRESHOLD, goal_switch_episodes, trajectory

__all__ = [
    "PRINT_STYLE",
    "LABELS",
    "print_style",
    "palette",
    "save_figure",
    "learning_curves",
    "sweep_certainty",
    "vte_by_group",
    "maze_paths",
    "theta_sweep",
    "zidphi_distribution",
    "gallery",
]

#: The shared print style (rcParams).
PRINT_STYLE = {
    "font.family": "sans-serif",
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "legend.fontsize": 7,
    "legend.frameon": False,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.linewidth": 0.8,
    "lines.linewidth": 1.2,
    "xtick.major.width": 0.8,
    "ytick.major.width": 0.8,
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.03,
}
#: Single-column figure size (inches).
SINGLE = (3.4, 2.4)
#: Double-column figure size (inches).
DOUBLE = (7.0, 2.8)

#: Axis labels of trial-table columns.
LABELS = {
    "path_length": "path length (cells)",
    "steps": "steps",
    "vte": "VTE decisions per trial",
    "vte_count": "VTE decisions per trial",
    "n_deliberations": "deliberations per trial",
    "sweep_depth_mean": "sweep depth (steps)",
    "certainty_mean": "decision certainty",
    "correct": "proportion correct",
    "idphi": "IdPhi (rad)",
    "zidphi": "zIdPhi",
    "vte_behav": "proportion VTE trials (zIdPhi > 0.25)",
}


@contextlib.contextmanager
def print_style() -> Iterator[None]:
    """Context in which :data:`PRINT_STYLE` applies (restored on exit)."""
    with mpl.rc_context(PRINT_STYLE):
        yield


def palette(names: Sequence[str]) -> dict[str, tuple[float, float, float]]:
    """One colour-blind-safe colour per name, in order."""
    names = list(dict.fromkeys(names))
    return dict(zip(names, sns.color_palette("colorblind", max(len(names), 3)), strict=False))


def _new(ax, fig, figsize, ncols: int = 1):
    """``(fig, ax)``: the given ones, or a new Agg-safe figure with ``ncols`` axes."""
    if ax is not None:
        first = ax[0] if isinstance(ax, (list, tuple, np.ndarray)) else ax
        return (fig or first.figure), ax
    fig = fig or Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(1, ncols) if ncols > 1 else fig.subplots()
    return fig, axes


def save_figure(fig: Figure, out_dir: str | Path, name: str, *,
                formats: Sequence[str] = ("png", "pdf"), dpi: int = 200) -> list[Path]:
    """Write ``fig`` as ``out_dir/name.<format>`` for each format; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    with print_style():
        for f in formats:
            p = out / f"{name}.{f}"
            fig.savefig(p, dpi=dpi, format=f)
            paths.append(p)
    return paths


def _label(measure: str) -> str:
    return LABELS.get(measure, measure.replace("_", " "))


# ----------------------------------------------------------------------------------------------
# Curves over episodes
# ----------------------------------------------------------------------------------------------

def _t_ci(v: np.ndarray) -> tuple[float, float]:
    """95 % t interval of the mean (the mean twice with fewer than two values)."""
    v = np.asarray(v, float)
    v = v[np.isfinite(v)]
    if v.size < 2:
        m = float(v.mean()) if v.size else np.nan
        return m, m
    h = sps.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size)
    return float(v.mean() - h), float(v.mean() + h)


def _t_band(v: pd.Series) -> pd.Series:
    lo, hi = _t_ci(v.to_numpy())
    return pd.Series({"mean": v.mean(), "lo": lo, "hi": hi})


def _phases_and_switches(ax: Axes, trials: pd.DataFrame, *, names: bool = True) -> None:
    """Shade every other phase, name the phases, and mark goal switches."""
    spans = trials.groupby("phase", sort=False)["episode"].agg(["min", "max"]).sort_values("min")
    for i, (name, r) in enumerate(spans.iterrows()):
        if i % 2 == 1:
            ax.axvspan(r["min"] - 0.5, r["max"] + 0.5, color="0.92", zorder=0, lw=0)
        if names and len(spans) > 1:
            ax.text((r["min"] + r["max"]) / 2, 1.0, str(name), transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=6.5, color="0.35")
    if "block" in trials:
        for e in goal_switch_episodes(trials):
            ax.axvline(e - 0.5, color="0.3", ls="--", lw=0.7, zorder=1)


def _curve(ax: Axes, trials: pd.DataFrame, measure: str, by: str, window: int,
           colours: dict) -> None:
    df = trials[["subject", by, "episode", measure]].copy()
    df[measure] = df[measure].astype(float)
    if window > 1:
        df[measure] = (df.sort_values("episode").groupby("subject")[measure]
                       .transform(lambda v: v.rolling(window, min_periods=1).mean()))
    agg = df.groupby([by, "episode"], sort=False)[measure].apply(_t_band).unstack()
    for g in dict.fromkeys(df[by]):
        a = agg.loc[g].sort_index()
        n = df.loc[df[by] == g, "subject"].nunique()
        ax.plot(a.index, a["mean"], color=colours[g], label=f"{g} (n = {n})")
        ax.fill_between(a.index, a["lo"].astype(float), a["hi"].astype(float),
                        color=colours[g], alpha=0.25, lw=0)
    ax.set_xlabel("episode")
    ax.set_ylabel(_label(measure))
    ax.margins(x=0)


def learning_curves(trials: pd.DataFrame, *, measure: str = "path_length", by: str = "group",
                    window: int = 1, ax: Axes | None = None, fig: Figure | None = None
                    ) -> tuple[Figure, Axes]:
    """Learning curves: mean over rats with a 95 % CI band, one line per group; phases shaded.

    Parameters
    ----------
    trials : pandas.DataFrame
        From :func:`hcvstr.analysis.measures.trial_table`.
    measure : str, default="path_length"
        Column to plot.
    by : str, default="group"
        One line per value (``"group"`` or ``"algorithm"``).
    window : int, default=1
        Moving average over this many episodes within each rat before averaging over rats.
    ax, fig : optional
        Draw into these.

    Returns
    -------
    (Figure, Axes)
    """
    with print_style():
        fig, ax = _new(ax, fig, SINGLE)
        _phases_and_switches(ax, trials)
        _curve(ax, trials, measure, by, window, palette(trials[by]))
        ax.legend(loc="upper right")
    return fig, ax


def sweep_certainty(trials: pd.DataFrame, *, by: str = "group", window: int = 1,
                    ax: Sequence[Axes] | None = None, fig: Figure | None = None
                    ) -> tuple[Figure, Sequence[Axes]]:
    """Sweep depth (top) and decision certainty (bottom) per episode, goal switches marked.

    The style of Huang et al. (2024) Figures 12 and 16–17: mean over rats with a 95 % CI band.

    Parameters
    ----------
    trials : pandas.DataFrame
        From :func:`hcvstr.analysis.measures.trial_table`.
    by : str, default="group"
        One line per value.
    window : int, default=1
        Moving average within each rat.
    ax : pair of Axes, optional
        Draw into these (depth, certainty).
    fig : Figure, optional

    Returns
    -------
    (Figure, pair of Axes)

    Raises
    ------
    MissingData
        When no subject has sweeps or certainty (no ventral striatum, no hippocampus).
    """
    have = [m for m in ("sweep_depth_mean", "certainty_mean")
            if trials[m].astype(float).fillna(0).abs().sum() > 0]
    if not have:
        raise MissingData("no subject swept or had a certainty signal: give a group an "
                          "algorithm with sweeps, e.g. `agent = { algorithm = \"vte-dyna-q\" }`")
    with print_style():
        if ax is None:
            fig = fig or Figure(figsize=(SINGLE[0], 3.6), layout="constrained")
            ax = fig.subplots(2, 1, sharex=True)
        else:
            fig = fig or ax[0].figure
        colours = palette(trials[by])
        for a, m in zip(ax, ("sweep_depth_mean", "certainty_mean"), strict=True):
            _phases_and_switches(a, trials, names=a is ax[0])
            if m in have:
                _curve(a, trials, m, by, window, colours)
            else:
                a.text(0.5, 0.5, "not recorded", transform=a.transAxes, ha="center")
        ax[0].set_xlabel("")
        ax[0].legend(loc="upper right")
    return fig, ax


# ----------------------------------------------------------------------------------------------
# VTE by group and trial type
# ----------------------------------------------------------------------------------------------

def vte_by_group(trials: pd.DataFrame, *, measure: str = "vte", trial_type: str = "trial_type",
                 by: str = "group", order: Sequence[str] | None = None, ax: Axes | None = None,
                 fig: Figure | None = None) -> tuple[Figure, Axes]:
    """VTE by group × trial type: bars of the mean over rats (95 % CI), each rat a point.

    Parameters
    ----------
    trials : pandas.DataFrame
        From :func:`hcvstr.analysis.measures.trial_table`.
    measure : str, default="vte"
        Per-trial measure, averaged within each rat and trial type (``"vte"``, ``"zidphi"``,
        ``"vte_behav"``, ``"correct"``, …).
    trial_type : str, default="trial_type"
        The trial label (``"trial_type"`` pre/post, ``"block_position"``, ``"around_switch"``,
        ``"n_choices"``).
    by : str, default="group"
        Groups on the x axis.
    order : sequence of str, optional
        Order of the trial types (default: ``pre, post`` / ``before, after`` / sorted).

    Returns
    -------
    (Figure, Axes)

    Raises
    ------
    MissingData
        When the measure has no values, or the label has a single value.
    """
    df = trials[trials[trial_type].astype(str) != ""].dropna(subset=[measure])
    if df.empty:
        raise MissingData(f"no trials with a value of {measure}"
                          + (f": {HINT_RECORD}" if measure in ("idphi", "zidphi", "vte_behav")
                             else ""))
    rats = (df.assign(**{measure: df[measure].astype(float)})
            .groupby([by, "subject", trial_type], sort=False)[measure].mean().reset_index())
    levels = list(dict.fromkeys(rats[trial_type]))
    known = [["pre", "post"], ["before", "after"], ["first", "middle", "last"]]
    if order is None:
        order = next(([k for k in o if k in levels] for o in known if set(levels) <= set(o)),
                     sorted(levels, key=str))
    groups = list(dict.fromkeys(trials[by]))
    with print_style():
        fig, ax = _new(ax, fig, SINGLE)
        colours = sns.color_palette("Greys", len(order) + 1)[1:]
        sns.barplot(data=rats, x=by, y=measure, hue=trial_type, order=groups, hue_order=order,
                    errorbar=_t_ci, palette=colours, edgecolor="0.2", linewidth=0.6,
                    err_kws={"linewidth": 0.9, "color": "0.1"}, capsize=0.15, ax=ax)
        sns.stripplot(data=rats, x=by, y=measure, hue=trial_type, order=groups, hue_order=order,
                      dodge=True, jitter=0.12, size=3, palette={k: "0.1" for k in order},
                      alpha=0.75, legend=False, ax=ax)
        ax.set_xlabel("")
        ax.set_ylabel(_label(measure))
        ax.legend(title=trial_type.replace("_", " "), loc="upper right")
    return fig, ax


def zidphi_distribution(trials: pd.DataFrame, *, by: str = "group",
                        threshold: float = VTE_THRESHOLD, ax: Axes | None = None,
                        fig: Figure | None = None) -> tuple[Figure, Axes]:
    """Distribution of zIdPhi over recorded trials per group, with the VTE threshold."""
    df = trials.dropna(subset=["zidphi"])
    if df.empty:
        raise MissingData(f"no zIdPhi: {HINT_RECORD}")
    with print_style():
        fig, ax = _new(ax, fig, SINGLE)
        sns.histplot(data=df, x="zidphi", hue=by, palette=palette(trials[by]), element="step",
                     stat="density", common_norm=False, bins=15, ax=ax)
        ax.axvline(threshold, color="0.2", ls="--", lw=0.8)
        ax.text(threshold, 1.0, f" VTE > {threshold:g}", transform=ax.get_xaxis_transform(),
                va="top", fontsize=6.5)
        ax.set_xlabel("zIdPhi (IdPhi z-scored within rat)")
    return fig, ax


# ----------------------------------------------------------------------------------------------
# Mazes, paths and sweeps
# ----------------------------------------------------------------------------------------------

def _draw_maze(ax: Axes, world: GridWorld, movers: Sequence[Mover] = ()) -> None:
    lay = world.layout
    h, w = lay.free.shape
    ax.imshow(np.where(lay.free, 1.0, 0.25), cmap="gray", vmin=0, vmax=1,
              extent=(-0.5, w - 0.5, h - 0.5, -0.5), interpolation="nearest", zorder=0)
    marked = bool(lay.choice_points) or world.choice_cells.mean() < 0.2
    for c in np.nonzero(world.choice_cells)[0] if marked else ():
        ax.add_patch(Rectangle((world.cell_x[c] - 0.5, world.cell_y[c] - 0.5), 1, 1,
                               color="#fde9c9", lw=0, zorder=0.5))
    for i, m in enumerate(movers):
        (x0, y0), (x1, y1) = m.track
        n = max(abs(x1 - x0), abs(y1 - y0))
        for k in range(n + 1):
            x = x0 + round(k * (x1 - x0) / max(n, 1))
            y = y0 + round(k * (y1 - y0) / max(n, 1))
            ax.add_patch(Rectangle((x - 0.5, y - 0.5), m.size[0], m.size[1], color="0.6",
                                   alpha=0.35, lw=0, zorder=0.6,
                                   label="moving obstacle track" if i == 0 and k == 0 else None))
    for name, (x, y) in {**lay.places, "S": lay.start}.items():
        ax.text(x, y, name, ha="center", va="center", fontsize=7, weight="bold", color="0.15",
                zorder=5)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for s in ax.spines.values():
        s.set_visible(False)


def _median_rat(ds: xr.Dataset, subjects: np.ndarray, episode: int) -> int:
    lengths = ds["path_length"].sel(episode=episode).values[subjects]
    order = np.argsort(lengths, kind="stable")
    return int(subjects[order[(len(order) - 1) // 2]])


def maze_paths(ds: xr.Dataset, *, recorded: int = -1, by: str = "group", ax: Axes | None = None,
               fig: Figure | None = None) -> tuple[Figure, Axes]:
    """The maze with each group's path in a recorded episode; moving obstacles' tracks in grey.

    For each group the rat whose path length in that episode is the group's median is drawn
    (slightly offset per group so that shared stretches stay visible).

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset with recorded trajectories and its protocol.
    recorded : int, default=-1
        Position along ``recorded`` (default: the last recorded episode).
    by : str, default="group"
        One path per value.

    Returns
    -------
    (Figure, Axes)

    Raises
    ------
    MissingData
        Without recorded trajectories or without the protocol's layout.
    """
    if not has_trajectories(ds):
        raise MissingData(f"no trajectories recorded, so no paths to draw: {HINT_RECORD}")
    world = world_of(ds)
    episode = int(ds["recorded"].values[recorded])
    names = np.asarray([str(v) for v in ds[by].values])
    groups = list(dict.fromkeys(names))
    colours = palette(groups)
    offsets = np.linspace(-0.15, 0.15, len(groups)) if len(groups) > 1 else [0.0]
    h, w = world.layout.free.shape
    lw = 1.4 if max(h, w) < 15 else 0.9
    with print_style():
        fig, ax = _new(ax, fig, (SINGLE[0] + 1.4, min(SINGLE[0] * h / w, 4.5) + 0.3))
        _draw_maze(ax, world, movers_of(ds))
        for g, off in zip(groups, offsets, strict=True):
            s = _median_rat(ds, np.nonzero(names == g)[0], episode)
            x, y = trajectory(ds, s, recorded, world)
            if not x.size:
                continue
            ax.plot(x + off, y + off, color=colours[g], lw=lw, zorder=3,
                    label=f"{g} (rat {int(ds['subject_in_group'].values[s])})")
            ax.plot(x[-1] + off, y[-1] + off, "o", ms=3, color=colours[g], zorder=4)
        ax.set_title(f"episode {episode}", fontsize=7)
        ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5))
    return fig, ax


def _pick_sweep(ds: xr.Dataset, world: GridWorld) -> tuple[int, int, int]:
    """The (subject, recorded, step) of the widest sweep recorded at a choice cell."""
    sx = ds["sweep_x"].values
    reach = np.isfinite(sx).sum(axis=(3, 4))
    tx, ty = ds["traj_x"].values, ds["traj_y"].values
    at_choice = np.zeros(reach.shape, dtype=bool)
    ok = np.isfinite(tx) & np.isfinite(ty)
    cells = np.full(reach.shape, -1)
    cells[ok] = world.cell_of[ty[ok].astype(int), tx[ok].astype(int)]
    valid = cells >= 0
    at_choice[valid] = world.choice_cells[cells[valid]]
    score = np.where(at_choice, reach, 0)
    if score.max() == 0:
        score = reach
    return tuple(int(i) for i in np.unravel_index(np.argmax(score), score.shape))


def theta_sweep(ds: xr.Dataset, *, subject: int | None = None, recorded: int | None = None,
                step: int | None = None, ax: Axes | Sequence[Axes] | None = None,
                fig: Figure | None = None) -> tuple[Figure, Axes | Sequence[Axes]]:
    """One theta sweep at the choice point: its branches over the maze, and how far ahead.

    Left: the maze, the rat's path so far (grey), the rat, and the cells each sweep branch
    reached at depths 1 … D (the decoded theta sequence), one colour per first action, the
    branch of the action taken drawn thicker. Right: the distance of each branch's decoded
    position from the rat against depth — the representation running ahead of the rat.

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset with recorded sweeps (``sweep_x``/``sweep_y``).
    subject, recorded, step : int, optional
        Which sweep (positions along the dims); default: the widest sweep at a choice cell.
    ax : Axes or pair of Axes, optional
        One Axes draws the maze panel only.

    Returns
    -------
    (Figure, pair of Axes) or (Figure, Axes)

    Raises
    ------
    MissingData
        Without recorded sweeps.
    """
    if not has_sweeps(ds):
        raise MissingData("no sweep branches recorded: " + HINT_RECORD
                          + " (with a sweeping algorithm such as vte-dyna-q)")
    world = world_of(ds)
    if subject is None or recorded is None or step is None:
        s0, r0, k0 = _pick_sweep(ds, world)
        subject = s0 if subject is None else subject
        recorded = r0 if recorded is None else recorded
        step = k0 if step is None else step
    bx = ds["sweep_x"].values[subject, recorded, step]
    by_ = ds["sweep_y"].values[subject, recorded, step]
    rx = float(ds["traj_x"].values[subject, recorded, step])
    ry = float(ds["traj_y"].values[subject, recorded, step])
    action = int(ds["traj_action"].values[subject, recorded, step]) if "traj_action" in ds else -1
    px = ds["traj_x"].values[subject, recorded, : step + 1]
    py = ds["traj_y"].values[subject, recorded, : step + 1]
    colours = sns.color_palette("colorblind", 8)
    single = ax is not None and not isinstance(ax, (list, tuple, np.ndarray))
    with print_style():
        if ax is None:
            fig = fig or Figure(figsize=DOUBLE, layout="constrained")
            ax = fig.subplots(1, 2, width_ratios=[1.3, 1])
        else:
            fig = fig or (ax if single else ax[0]).figure
        maze_ax = ax if single else ax[0]
        _draw_maze(maze_ax, world, movers_of(ds))
        maze_ax.plot(px, py, color="0.55", lw=1.2, zorder=2, label="path so far")
        for b in range(bx.shape[0]):
            ok = np.isfinite(bx[b])
            if not ok.any():
                continue
            xs, ys = np.r_[rx, bx[b][ok]], np.r_[ry, by_[b][ok]]
            wide = b == action
            maze_ax.plot(xs, ys, color=colours[b], lw=2.2 if wide else 1.0, zorder=3,
                         alpha=0.95, label=f"{ACTIONS[b]}{' (taken)' if wide else ''}")
            maze_ax.scatter(xs[1:], ys[1:], s=np.linspace(14, 4, ok.sum()), color=colours[b],
                            zorder=4, lw=0)
        maze_ax.plot(rx, ry, "o", ms=6, mfc="white", mec="0.1", zorder=6)
        episode = int(ds["recorded"].values[recorded])
        maze_ax.set_title(f"rat {subject}, episode {episode}, step {step}", fontsize=7)
        if not single:
            ahead = ax[1]
            for b in range(bx.shape[0]):
                ok = np.isfinite(bx[b])
                if ok.any():
                    d = np.hypot(bx[b][ok] - rx, by_[b][ok] - ry)
                    ahead.plot(np.arange(1, ok.sum() + 1), d, "o-", ms=2.5, color=colours[b],
                               lw=2.0 if b == action else 0.9, label=ACTIONS[b])
            ahead.set_xlabel("sweep depth")
            ahead.set_ylabel("decoded position ahead of the rat (cells)")
            ahead.legend(title="first action", ncol=2, loc="upper left")
    return fig, ax


def gallery(out_dir: str | Path, *, dpi: int = 90) -> list[Path]:
    """Render every figure from small synthetic datasets (the images of ``docs/analysis.md``).

    ``python -m hcvstr.analysis.figures docs/img`` regenerates them.
    """
    from .measures import trial_table as _trials
    from .synthetic import make_dataset

    sr = make_dataset("bett2012_spatial_reversal", n_subjects=6, seed=3)
    tr = make_dataset("tmaze_reversal", n_subjects=6, seed=3)
    dyn = make_dataset("huang2024_dynamic", n_subjects=4, seed=3)
    t_sr, t_tr, t_dyn = _trials(sr), _trials(tr), _trials(dyn)
    made = {
        "learning_curves": learning_curves(t_dyn, window=3),
        "sweep_certainty": sweep_certainty(t_tr),
        "vte_by_group": vte_by_group(t_sr),
        "zidphi": zidphi_distribution(t_sr),
        "maze_paths": maze_paths(dyn),
        "theta_sweep": theta_sweep(tr),
    }
    paths = []
    for name, (fig, _) in made.items():
        paths += save_figure(fig, out_dir, f"analysis_{name}", formats=("png",), dpi=dpi)
    return paths


if __name__ == "__main__":
    import sys

    for p in gallery(sys.argv[1] if len(sys.argv) > 1 else "docs/img"):
        print(p)
