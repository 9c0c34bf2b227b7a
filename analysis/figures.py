"""Figures for papers: learning curves, sweeps and certainty, VTE by group, mazes, theta sweeps.

Every function takes an optional ``ax`` (and ``fig``) and returns ``(fig, ax)``; two-panel
figures take and return a pair of axes. Figures are built on :class:`matplotlib.figure.Figure`
directly, never through ``pyplot``, so they render without a display (the Agg canvas) and leave
no global state behind. :data:`PRINT_STYLE` is the shared style (8 pt sans-serif, no top/right
spines, TrueType fonts in PDF, the Okabe–Ito colour-blind-safe palette); :func:`save_figure`
writes PNG and PDF.

A function whose data are missing raises :class:`~hcvstr.analysis.data.MissingData` naming what to
add to the protocol.

What a journal asks of them, everywhere: bands and error bars are **bootstrap percentile
intervals of the mean over rats** (a mean of values in a range stays in that range, so a band of
proportions stays in [0, 1] and one of path lengths or counts above 0); legends sit outside the
data area, under a one-column figure this module makes (beside the axes of a figure passed in),
and name every line drawn; colours come from :data:`OKABE_ITO` (8 colour-blind-safe colours, none
repeated within a figure of up to 8 groups or sweep branches); a bar of height 0 carries a "0"
and a bar without data "n/a", so that neither looks missing; accuracy plots carry the chance
line (1 / number of choices of each trial); serial reversals mark every rat's own goal switches
in a rug of thin ticks, one row per rat, in an axes of its own under the data axes (never inside
the data's range; :func:`switch_marks` says what a curve figure marks, for its caption); the x axis
counts **trials** on choice tasks (rat tasks: at least two places to choose from) and
**episodes** in single-goal navigation mazes (:func:`time_unit`); rats are named ``"<group>
<index in group>"`` in every figure (:func:`rat_name`); multi-panel figures get panel letters
(:func:`panel_letters`); and the print style is applied to axes passed in (:func:`style_axes`).
"""

from __future__ import annotations

# basic
import contextlib
import io
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

# framework
import matplotlib as mpl
import numpy as np
import pandas as pd
import seaborn as sns
import xarray as xr
from matplotlib import patheffects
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
    "maze_blocks",
    "route_choices",
    "gallery",
    "bootstrap_band",
    "time_unit",
    "rat_name",
    "panel_letters",
    "style_axes",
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
#: Single-plot figure with its legend outside, on the right (inches).
SINGLE_WIDE = (4.6, 2.4)
#: A one-column curve figure, its legend under the axes (inches).
CURVE = (SINGLE[0], 2.7)

#: Okabe & Ito's colour-blind-safe qualitative palette (Okabe & Ito 2008; Wong 2011, Nat.
#: Methods 8:441): blue, orange, bluish green, vermillion, reddish purple, sky blue, black,
#: yellow. Groups take them in this order (yellow, the faintest line on white, only for an
#: eighth group); sweep branches by first action (:data:`BRANCH_COLOURS`).
OKABE_ITO = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#000000",
             "#F0E442")
#: The colour of a sweep branch by its first action (``hcvstr.ACTIONS`` order N, NE, E, SE, S,
#: SW, W, NW): the 8 Okabe–Ito colours, each once; the paler yellow and sky blue on diagonals.
BRANCH_COLOURS = ("#0072B2", "#56B4E9", "#009E73", "#F0E442", "#D55E00", "#E69F00", "#CC79A7",
                  "#000000")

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


#: Bootstrap resamples of the rats for every band and error bar.
N_BOOT = 2000
#: Seed of the bootstrap when no generator is passed (figures are reproducible).
BOOT_SEED = 0
#: Place letters are drawn above every path, sweep branch and marker.
PLACE_ZORDER = 10
#: Legend placement outside the data area (right of the axes).
_OUTSIDE = dict(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)


@contextlib.contextmanager
def print_style() -> Iterator[None]:
    """Context in which :data:`PRINT_STYLE` applies (restored on exit)."""
    with mpl.rc_context(PRINT_STYLE):
        yield


def style_axes(ax: Axes) -> Axes:
    """Apply :data:`PRINT_STYLE` to an existing Axes (one made outside :func:`print_style`).

    Axes read the style when they are made; axes a user passes in get the spines, line widths
    and font sizes here.
    """
    st = PRINT_STYLE
    for side in ("top", "right"):
        ax.spines[side].set_visible(st[f"axes.spines.{side}"])
    for sp in ax.spines.values():
        sp.set_linewidth(st["axes.linewidth"])
    ax.tick_params(axis="x", labelsize=st["xtick.labelsize"], width=st["xtick.major.width"])
    ax.tick_params(axis="y", labelsize=st["ytick.labelsize"], width=st["ytick.major.width"])
    ax.xaxis.label.set_fontsize(st["axes.labelsize"])
    ax.yaxis.label.set_fontsize(st["axes.labelsize"])
    ax.title.set_fontsize(st["axes.titlesize"])
    return ax


def _legend(ax: Axes, **kw):
    """A legend outside the data area (right of the axes), in the print style."""
    kw = {**_OUTSIDE, "fontsize": PRINT_STYLE["legend.fontsize"],
          "frameon": PRINT_STYLE["legend.frameon"],
          "title_fontsize": PRINT_STYLE["legend.fontsize"], **kw}
    return ax.legend(**kw)


#: Characters of 7 pt legend text that fit across a one-column figure (3.4 in, about 3.5 pt
#: a character), a short handle and the column gap counted as 5 characters an entry.
_BELOW_CHARS = 70


def _legend_below(fig: Figure, ax: Axes, *, made: bool, handles=None, labels=None, **kw):
    """The legend under the figure (a one-column figure this module made), else beside ``ax``.

    Under: ``fig.legend(loc="outside lower center")`` in as many columns as fit across
    :data:`SINGLE` (constrained layout keeps it clear of the axes and their x label). A figure
    or axes the caller passed in keeps the legend beside the axes (:func:`_legend`), so that it
    never covers the caller's other panels.
    """
    if handles is None:
        handles, labels = ax.get_legend_handles_labels()
    # the groups first, then the marks (goal switch, chance), whatever order they were drawn in
    marks = [getattr(h, "get_gid", lambda: None)() in ("switch", "chance") for h in handles]
    order = sorted(range(len(handles)), key=lambda i: marks[i])
    handles, labels = [handles[i] for i in order], [labels[i] for i in order]
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    if not made or not isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine):
        return _legend(ax, handles=handles, labels=labels, **kw)
    width = max((len(str(lab)) for lab in labels), default=1) + 5
    ncols = max(1, min(len(labels), _BELOW_CHARS // width))
    kw = {"fontsize": PRINT_STYLE["legend.fontsize"], "frameon": PRINT_STYLE["legend.frameon"],
          "title_fontsize": PRINT_STYLE["legend.fontsize"], "handlelength": 1.6,
          "columnspacing": 1.0, **kw}
    return fig.legend(handles, labels, loc="outside lower center", ncols=ncols, **kw)


def panel_letters(axes: Sequence[Axes], *, start: str = "a") -> list:
    """Bold panel letters (a, b, …) at the top left of each Axes, outside the data area."""
    out = []
    for i, a in enumerate(axes):
        out.append(a.text(-0.02, 1.02, chr(ord(start) + i), transform=a.transAxes,
                          ha="right", va="bottom", fontsize=9, weight="bold",
                          gid="panel-letter"))
    return out


def time_unit(trials: pd.DataFrame) -> str:
    """``"trial"`` on choice tasks (rat tasks), ``"episode"`` in single-goal navigation mazes.

    A task whose trials choose between at least two places (``n_choices ≥ 2`` in the trial
    table: the T-maze, the plus maze of Bett et al.) is a rat task, counted in trials; a maze
    with a single goal (the robot mazes of Huang et al. 2024) is counted in episodes.
    """
    if "n_choices" in trials and pd.to_numeric(trials["n_choices"], errors="coerce").max() >= 2:
        return "trial"
    return "episode"


def rat_name(group: object, index: object) -> str:
    """How every figure names a rat: ``"<group> <index in its group>"``, e.g. ``"sham 3"``."""
    return f"{group} {int(index)}"


def bootstrap_band(values: np.ndarray, *, level: float = 0.95, n_boot: int = N_BOOT,
                   rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray]:
    """Mean over rats and its bootstrap percentile interval, per row.

    Parameters
    ----------
    values : array (n_points, n_rats)
        One column per rat (NaN = missing).
    level : float, default=0.95
        Coverage.
    n_boot : int, default=N_BOOT
        Resamples of the rats (with replacement).
    rng : numpy.random.Generator, optional
        Default: ``default_rng(BOOT_SEED)``.

    Returns
    -------
    (mean, low, high)
        Each of length ``n_points``. Every resampled mean lies within the rats' own range, so
        the band stays inside the measure's possible range (a proportion in [0, 1]).
    """
    rng = np.random.default_rng(BOOT_SEED) if rng is None else rng
    v = np.asarray(values, float)
    if v.ndim == 1:
        v = v[:, None]
    n_pts, n = v.shape
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(v, axis=1)
        if n < 2:
            return mean, mean.copy(), mean.copy()
        idx = rng.integers(0, n, size=(n_boot, n))
        # how often each resample drew each rat: a resample's mean over the rats it drew (NaN
        # left out) is then a weighted sum, one matrix product for every point at once
        counts = np.bincount((idx + n * np.arange(n_boot)[:, None]).ravel(),
                             minlength=n_boot * n).reshape(n_boot, n).astype(float).T
        finite = np.isfinite(v)
        lo, hi = np.empty(n_pts), np.empty(n_pts)
        q = [50 * (1 - level), 50 * (1 + level)]
        for a in range(0, n_pts, 1024):
            ok = finite[a:a + 1024]
            means = (np.where(ok, v[a:a + 1024], 0.0) @ counts) / (ok @ counts)  # (pts, n_boot)
            # rows without NaN: np.percentile, vectorised, gives nanpercentile's values bit for
            # bit (nanpercentile loops over the rows in Python); rows with NaN keep it
            gaps = np.isnan(means).any(axis=1)
            band = np.empty((2, len(means)))
            if not gaps.all():
                band[:, ~gaps] = np.percentile(means[~gaps], q, axis=1)
            if gaps.any():
                band[:, gaps] = np.nanpercentile(means[gaps], q, axis=1)
            lo[a:a + 1024], hi[a:a + 1024] = band
    return mean, lo, hi


def _first_seen(values) -> list:
    """The distinct values in the order they first appear (``list(dict.fromkeys(values))``).

    A column of the trial table is handled by :func:`pandas.unique` (hashing in C instead of
    iterating 60 000 rows in Python).
    """
    if isinstance(values, (pd.Series, pd.Index, np.ndarray)):
        return pd.unique(values).tolist()
    return list(dict.fromkeys(values))


def palette(names: Sequence[str]) -> dict[str, tuple[float, float, float]]:
    """One colour per name, in order of first appearance, none repeated.

    Up to 8 names: :data:`OKABE_ITO` in order (colour-blind safe). More names than that cannot
    all be told apart by colour alone; they get evenly spaced hues (``husl``), still distinct.
    """
    names = _first_seen(names)
    if len(names) <= len(OKABE_ITO):
        colours = [mpl.colors.to_rgb(c) for c in OKABE_ITO]
    else:
        colours = sns.color_palette("husl", len(names))
    return dict(zip(names, colours, strict=False))


def _new(ax, fig, figsize, ncols: int = 1):
    """``(fig, ax)``: the given ones, or a new Agg-safe figure with ``ncols`` axes."""
    if ax is not None:
        many = isinstance(ax, (list, tuple, np.ndarray))
        first = ax[0] if many else ax
        for a in (np.ravel(ax) if many else [ax]):
            style_axes(a)
        return (fig or first.figure), ax
    fig = fig or Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(1, ncols) if ncols > 1 else fig.subplots()
    return fig, axes


#: Characters every embedded font subset holds (printable ASCII, the minus sign of tick labels,
#: the ligatures matplotlib's text shaping uses, symbols of the labels), so that the font a PDF
#: embeds does not depend on which figures the process drew before it.
_BASE_CHARS = "".join(chr(c) for c in range(0x20, 0x7F)) + "−–—±×≤≥Δθφμσ…°·ﬁﬂ"


@dataclass(frozen=True)
class _FontSubset:
    """One font's subset as embedded in PDF / PS files: the glyphs, the font file, the map."""

    glyphs: frozenset
    data: bytes
    glyph_index_map: dict


#: ``(font path, face index)`` → the subset of that font this process embeds in every PDF.
_SUBSETS: dict[tuple[str, int], _FontSubset] = {}


def _font_subset(fontfile, glyphs):
    """``_backend_pdf_ps.get_glyphs_subset`` that subsets each font once per process.

    Matplotlib subsets the TrueType font anew for every PDF it writes (fontTools parses the
    font's layout tables each time: about 0.2 s per font and file, half the cost of a PDF).
    Here the subset holds :data:`_BASE_CHARS` plus every glyph any figure of this process
    asked for; a figure that needs a glyph outside it makes the subset again, with that glyph added.
    The PDF shows the same glyph outlines and widths; its font file has the glyphs of the
    other figures too (a few kB).
    """
    from fontTools.ttLib import TTFont
    from matplotlib.backends import _backend_pdf_ps as pdf_ps
    from matplotlib.ft2font import FT2Font

    key = (str(fontfile), int(getattr(fontfile, "face_index", 0)))
    glyphs = {int(g) for g in glyphs}
    have = _SUBSETS.get(key)
    if have is None or not glyphs <= have.glyphs:
        base = set() if have is not None else {
            g for c, g in FT2Font(key[0], face_index=key[1]).get_charmap().items()
            if chr(c) in _BASE_CHARS}
        want = glyphs | base | (have.glyphs if have is not None else set())
        with _ORIGINAL_SUBSET(fontfile, want) as made:
            data = pdf_ps.font_as_file(made.font).getvalue()
            have = _FontSubset(frozenset(want), data, dict(made.glyph_index_map))
        _SUBSETS[key] = have
    return pdf_ps.SubsetResults(TTFont(io.BytesIO(have.data)), have.glyph_index_map)._as_cm()


def _original_subset():
    """Matplotlib's own ``get_glyphs_subset``, or None where its private API differs."""
    try:
        from matplotlib.backends import _backend_pdf_ps as pdf_ps
    except ImportError:  # pragma: no cover
        return None
    import inspect

    fn = getattr(pdf_ps, "get_glyphs_subset", None)
    # matplotlib >= 3.11: get_glyphs_subset(fontfile: FontPath, glyphs: set of glyph indices)
    ok = (fn is not None and hasattr(pdf_ps, "SubsetResults") and hasattr(pdf_ps, "font_as_file")
          and list(inspect.signature(fn).parameters) == ["fontfile", "glyphs"])
    return fn if ok else None


_ORIGINAL_SUBSET = _original_subset()


@contextlib.contextmanager
def _subset_fonts_once() -> Iterator[None]:
    """Within this context matplotlib's PDF / PS backends subset each font once (restored)."""
    if _ORIGINAL_SUBSET is None:
        yield
        return
    from matplotlib.backends import _backend_pdf_ps as pdf_ps

    pdf_ps.get_glyphs_subset = _font_subset
    try:
        yield
    finally:
        pdf_ps.get_glyphs_subset = _ORIGINAL_SUBSET


def warm_up() -> None:
    """Render a small figure to PNG and PDF in memory: fonts loaded, font subsets made.

    Called before forking report workers (:func:`hcvstr.analysis.report.write_report`), so
    that they inherit what every process pays for on its first figure (about 0.5 s) instead
    of each paying it again.
    """
    with print_style():
        fig = Figure(figsize=(2, 1))
        ax = fig.subplots()
        ax.plot([0, 1], [0, 1])
        ax.set_title(_BASE_CHARS)
        ax.text(0, 0, _BASE_CHARS, weight="bold")
        with _subset_fonts_once():
            for f in ("png", "pdf"):
                fig.savefig(io.BytesIO(), format=f)


def save_figure(fig: Figure, out_dir: str | Path, name: str, *,
                formats: Sequence[str] = ("png", "pdf"), dpi: int = 200) -> list[Path]:
    """Write ``fig`` as ``out_dir/name.<format>`` for each format; returns the paths.

    The first format is laid out (constrained layout, tight bounding box) as ``savefig`` does;
    the others reuse that layout and box instead of laying the figure out again: one draw each,
    not two (with any layout engine set, even ``"none"``'s placeholder, ``savefig`` first draws
    the figure once more to lay it out). PDF (and PS) files embed TrueType (Type 42) fonts,
    subset once per process (:func:`_font_subset`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    with print_style(), _subset_fonts_once():
        box = None
        for f in formats:
            p = out / f"{name}.{f}"
            if box is None:
                fig.savefig(p, dpi=dpi, format=f)
                if len(formats) > 1 and mpl.rcParams["savefig.bbox"] == "tight":
                    shown = fig.get_dpi()
                    fig.set_dpi(dpi)       # text extents as in the file just written
                    try:
                        box = fig.get_tightbbox().padded(mpl.rcParams["savefig.pad_inches"])
                    finally:
                        fig.set_dpi(shown)
            else:
                # no layout engine at all (not even "none"'s placeholder, for which savefig
                # still lays the figure out in a dry-run draw): the layout is the first format's
                engine = fig.get_layout_engine()
                fig._layout_engine = None
                try:
                    fig.savefig(p, dpi=dpi, format=f, bbox_inches=box)
                finally:
                    fig._layout_engine = engine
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
    """Shade every other phase, name the phases, and mark goal switches shared by most rats.

    Each rat's own switches (serial reversals, where every rat switches when it meets the
    criterion) are :func:`_switch_rug`.
    """
    spans = trials.groupby("phase", sort=False)["episode"].agg(["min", "max"]).sort_values("min")
    for i, (name, r) in enumerate(spans.iterrows()):
        if i % 2 == 1:
            ax.axvspan(r["min"] - 0.5, r["max"] + 0.5, color="0.92", zorder=0, lw=0)
        if names and len(spans) > 1:
            ax.text((r["min"] + r["max"]) / 2, 1.0, str(name), transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=6.5, color="0.35")
    if "block" in trials:
        for i, e in enumerate(goal_switch_episodes(trials)):
            ax.axvline(e - 0.5, color="0.3", ls="--", lw=0.7, zorder=1, gid="switch",
                       label="goal switch" if i == 0 else "_goal switch")


#: Height of the switch rug's own axes (fraction of the data axes' height): per rat row, at
#: least and at most; and the gap between it and the data axes above it.
RUG_ROW, RUG_MIN, RUG_MAX, RUG_GAP = 0.018, 0.08, 0.22, 0.03


def _own_switches(trials: pd.DataFrame) -> pd.DataFrame:
    """The trials that start a new block for their rat, except switches most rats share."""
    if "block" not in trials:
        return trials.iloc[:0]
    shared = goal_switch_episodes(trials)
    df = trials.sort_values(["subject", "episode"])
    changed = (df["block"] != df.groupby("subject")["block"].shift()) & (df["block"] > 0)
    return df[changed & ~df["episode"].isin(shared)]


def switch_marks(trials: pd.DataFrame) -> tuple[bool, bool]:
    """What a curve figure of ``trials`` marks: ``(dashed lines, rug)``.

    Dashed vertical lines at the goal switches that at least half of the rats share
    (:func:`~hcvstr.analysis.measures.goal_switch_episodes`); a rug of each rat's own switches
    (serial reversals, where every rat switches when it meets the criterion) under the data
    axes. For captions that say exactly what is drawn.
    """
    if "block" not in trials:
        return False, False
    return bool(goal_switch_episodes(trials)), not _own_switches(trials).empty


def _switch_rug(ax: Axes, trials: pd.DataFrame, *, colours: dict | None = None,
                by: str = "group") -> Axes | None:
    """Each rat's own goal switches as thin ticks, one row per rat, in an axes of its own.

    The rug axes (gid ``"switch-rug"``, in ``ax.child_axes``) lies under ``ax``, shares its x
    axis and carries its tick labels and x label, so that no tick is drawn inside the data's
    y range. Switches shared by most rats (dashed lines in ``ax``) are left out. Returns the
    rug axes, or None when no rat has a switch of its own.
    """
    own = _own_switches(trials)
    if own.empty:
        return None
    order = {g: i for i, g in enumerate(_first_seen(trials[by]))}
    group_of = trials.groupby("subject", sort=False)[by].first()
    rats = sorted(group_of.index, key=lambda r: (order[group_of[r]], r))
    row = {r: i for i, r in enumerate(rats)}
    h = min(RUG_MAX, max(RUG_MIN, RUG_ROW * len(rats)))
    xlim = ax.get_xlim()                  # the data's range: the rug's ticks add no margin
    rug = ax.inset_axes([0.0, -RUG_GAP - h, 1.0, h], sharex=ax)
    rug.set_gid("switch-rug")
    colours = colours or {}
    # every rat's ticks in one collection (one vlines call per rat cost 6 ms each)
    k = own["subject"].map(row).to_numpy(float)
    rug.vlines(own["episode"].to_numpy() - 0.5, k + 0.1, k + 0.9,
               colors=[colours.get(g, "0.3") for g in own[by]], lw=0.6, gid="switch-rug",
               label="goal switch (one row per rat)")
    rug.set_ylim(len(rats), 0)            # the first rat on top, as in the legend's order
    ax.set_xlim(xlim)
    rug.set_yticks([])
    for side in ("top", "right", "left"):
        rug.spines[side].set_visible(False)
    rug.set_ylabel("goal\nswitches", rotation=0, ha="right", va="center",
                   fontsize=PRINT_STYLE["legend.fontsize"] - 0.5, labelpad=2)
    # the rug carries the x axis: its tick labels and label under the rug, not between
    rug.set_xlabel(ax.get_xlabel())
    ax.set_xlabel("")
    ax.tick_params(axis="x", labelbottom=False)
    style_axes(rug)
    rug.spines["left"].set_visible(False)
    rug.yaxis.label.set_fontsize(PRINT_STYLE["legend.fontsize"] - 0.5)
    return rug


def _curve(ax: Axes, trials: pd.DataFrame, measure: str, by: str, window: int,
           colours: dict, rng: np.random.Generator | None = None) -> None:
    """Mean over rats with its bootstrap percentile band (:func:`bootstrap_band`)."""
    df = trials[["subject", by, "episode", measure]].copy()
    df[measure] = df[measure].astype(float)
    if window > 1:
        df[measure] = (df.sort_values("episode").groupby("subject")[measure]
                       .transform(lambda v: v.rolling(window, min_periods=1).mean()))
    rng = np.random.default_rng(BOOT_SEED) if rng is None else rng
    for g in _first_seen(df[by]):
        wide = df[df[by] == g].pivot_table(index="episode", columns="subject", values=measure,
                                           aggfunc="mean", dropna=False).sort_index()
        mean, lo, hi = bootstrap_band(wide.to_numpy(), rng=rng)
        n = wide.shape[1]
        ax.plot(wide.index, mean, color=colours[g], label=f"{g} (n = {n})", zorder=3)
        ax.fill_between(wide.index, lo, hi, color=colours[g], alpha=0.25, lw=0, zorder=2)
    ax.set_xlabel(time_unit(trials))
    ax.set_ylabel(_label(measure))
    ax.margins(x=0)


def _chance(ax: Axes, trials: pd.DataFrame, chance: float | bool | None) -> None:
    """The chance line of an accuracy plot: ``1 / n_choices`` of each trial (or ``chance``)."""
    if chance is False:
        return
    if chance is None or chance is True:
        if "n_choices" not in trials:
            return
        level = 1.0 / trials.groupby("episode")["n_choices"].mean().sort_index()
        level = level[np.isfinite(level) & (level < 1)]
        if level.empty:
            return
        if level.nunique() == 1:
            ax.axhline(float(level.iloc[0]), color="0.25", ls=":", lw=0.9, zorder=1.8,
                       gid="chance", label=f"chance (1/{1 / level.iloc[0]:.0f})")
        else:
            ax.step(level.index, level.to_numpy(), where="mid", color="0.25", ls=":", lw=0.9,
                    zorder=1.8, gid="chance", label="chance (1 / choices)")
    else:
        ax.axhline(float(chance), color="0.25", ls=":", lw=0.9, zorder=1.8, gid="chance",
                   label=f"chance ({float(chance):.2g})")


def learning_curves(trials: pd.DataFrame, *, measure: str = "path_length", by: str = "group",
                    window: int = 1, chance: float | bool | None = None,
                    rng: np.random.Generator | None = None, ax: Axes | None = None,
                    fig: Figure | None = None) -> tuple[Figure, Axes]:
    """Learning curves: mean over rats with a 95 % bootstrap band, one line per group.

    Phases shaded, goal switches marked: dashed where most rats share them, and each rat's own
    (serial reversals) in a rug axes under ``ax`` that then carries the x axis (its tick labels
    and label; ``ax.child_axes``, :func:`switch_marks`). The legend lies under the figure when
    this function makes it, beside ``ax`` when ``ax`` is given; the x axis counts trials or
    episodes (:func:`time_unit`).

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
    chance : float or bool, optional
        The chance line of ``measure="correct"``: default ``1 / n_choices`` of each trial (from
        the dataset's places or the phase's choices); a number sets it, False omits it.
    rng : numpy.random.Generator, optional
        For the bootstrap (default: seeded, reproducible).
    ax, fig : optional
        Draw into these (the print style is applied to ``ax``).

    Returns
    -------
    (Figure, Axes)
    """
    made = ax is None
    with print_style():
        fig, ax = _new(ax, fig, CURVE)
        colours = palette(trials[by])
        _phases_and_switches(ax, trials)
        _curve(ax, trials, measure, by, window, colours, rng)
        if measure == "correct":
            _chance(ax, trials, chance)
            ax.set_ylim(-0.02, 1.02)
        _switch_rug(ax, trials, colours=colours, by=by)
        _legend_below(fig, ax, made=made)
    return fig, ax


def sweep_certainty(trials: pd.DataFrame, *, by: str = "group", window: int = 1,
                    rng: np.random.Generator | None = None,
                    ax: Sequence[Axes] | None = None, fig: Figure | None = None,
                    letters: bool | None = None) -> tuple[Figure, Sequence[Axes]]:
    """Sweep depth (top) and decision certainty (bottom) per episode, goal switches marked.

    The style of Huang et al. (2024) Figures 12 and 16–17: mean over rats with a 95 % bootstrap
    band.

    Parameters
    ----------
    trials : pandas.DataFrame
        From :func:`hcvstr.analysis.measures.trial_table`.
    by : str, default="group"
        One line per value.
    window : int, default=1
        Moving average within each rat.
    rng : numpy.random.Generator, optional
        For the bootstrap.
    ax : pair of Axes, optional
        Draw into these (depth, certainty).
    fig : Figure, optional
    letters : bool, optional
        Panel letters a, b (default: when this function makes the figure).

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
        made = ax is None
        if ax is None:
            fig = fig or Figure(figsize=(SINGLE[0], 3.8), layout="constrained")
            ax = fig.subplots(2, 1, sharex=True)
        else:
            fig = fig or ax[0].figure
            for a in ax:
                style_axes(a)
        colours = palette(trials[by])
        rng = np.random.default_rng(BOOT_SEED) if rng is None else rng
        for a, m in zip(ax, ("sweep_depth_mean", "certainty_mean"), strict=True):
            _phases_and_switches(a, trials, names=a is ax[0])
            if m in have:
                _curve(a, trials, m, by, window, colours, rng)
            else:
                a.text(0.5, 0.5, "not recorded", transform=a.transAxes, ha="center")
        ax[0].set_xlabel("")
        # one rug, under the lower panel (the one with the x axis), not between the panels
        _switch_rug(ax[-1], trials, colours=colours, by=by)
        handles, labels = ax[0].get_legend_handles_labels()
        if not handles:
            handles, labels = ax[-1].get_legend_handles_labels()
        _legend_below(fig, ax[0], made=made, handles=handles, labels=labels)
        if made if letters is None else letters:
            panel_letters(ax)
    return fig, ax


# ----------------------------------------------------------------------------------------------
# VTE by group and trial type
# ----------------------------------------------------------------------------------------------

def _bar_ci(values: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Bootstrap percentile interval of the mean of one bar's rats (as seaborn's ``barplot``).

    ``N_BOOT`` resamples from ``default_rng(BOOT_SEED)``, new for every bar; NaN with fewer
    than two rats (no error bar).
    """
    n = len(values)
    if n < 2:
        return np.nan, np.nan
    idx = np.random.default_rng(BOOT_SEED).integers(0, n, (N_BOOT, n), dtype=np.intp)
    means = values[idx].mean(axis=1)
    edge = 50 * (1 - level)
    lo, hi = np.nanpercentile(means, (edge, 100 - edge))
    return float(lo), float(hi)


def _mark_flat_bars(ax: Axes, order: Sequence, groups: Sequence, width: float,
                    by_cell: dict) -> None:
    """Label the bars that would look missing.

    "0" on a bar of height 0, its value on a bar lower than 2 % of the y range, "n/a" where a
    bar has no rats (gids ``"zero-bar"``, ``"small-bar"``, ``"empty-bar"``).
    """
    lo, hi = ax.get_ylim()
    # many narrow bars: the labels upright would run into each other
    upright = len(order) * len(groups) <= 8
    for h, level in enumerate(order):
        x = np.arange(len(groups)) - 0.4 + width * (h + 0.5)
        for xi, g in zip(x, groups, strict=True):
            v = by_cell.get((g, level), np.empty(0))
            v = v[np.isfinite(v)]
            mean = float(np.mean(v)) if len(v) else np.nan
            if not len(v):
                text, gid = "n/a", "empty-bar"
            elif abs(mean) <= 1e-9 * max(1.0, hi - lo):   # 0, or 0 up to rounding (-1e-17)
                text, gid = "0", "zero-bar"
            elif abs(mean) < 0.02 * (hi - lo):
                text, gid = f"{mean:.1g}", "small-bar"
            else:
                continue
            ax.annotate(text, (xi, 0.0), xytext=(0, 3), textcoords="offset points",
                        ha="center", va="bottom", fontsize=6, color="0.2", gid=gid,
                        rotation=0 if upright else 90, annotation_clip=False)


def vte_by_group(trials: pd.DataFrame, *, measure: str = "vte", trial_type: str = "trial_type",
                 by: str = "group", order: Sequence[str] | None = None,
                 rng: np.random.Generator | None = None, ax: Axes | None = None,
                 fig: Figure | None = None) -> tuple[Figure, Axes]:
    """VTE by group × trial type: bars of the mean over rats (95 % bootstrap CI), rats as points.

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
    rng : numpy.random.Generator, optional
        For the horizontal jitter of the rats' points (default: ``default_rng(BOOT_SEED)``, so
        the figure is the same on every run).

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
    levels = _first_seen(rats[trial_type])
    known = [["pre", "post"], ["before", "after"], ["first", "middle", "last"]]
    if order is None:
        order = next(([k for k in o if k in levels] for o in known if set(levels) <= set(o)),
                     sorted(levels, key=str))
    groups = _first_seen(trials[by])
    rng = np.random.default_rng(BOOT_SEED) if rng is None else rng
    # the layout of seaborn's barplot + stripplot(dodge=True): bars 0.8 wide per group, split
    # between the trial types; caps 0.15 of a bar; points jittered ± 0.12 / (trial types)
    n_h = len(order)
    width = 0.8 / n_h
    cap = 0.15 / n_h / 2
    jitter = 0.12 / n_h
    by_cell = {key: part[measure].to_numpy(float)
               for key, part in rats.groupby([by, trial_type], sort=False)}
    made = ax is None
    with print_style():
        fig, ax = _new(ax, fig, CURVE)
        colours = sns.color_palette("Greys", n_h + 1)[1:]
        for h, level in enumerate(order):
            x = np.arange(len(groups)) - 0.4 + width * (h + 0.5)
            cells = [by_cell.get((g, level), np.empty(0)) for g in groups]
            means = [float(np.mean(v)) if len(v) else np.nan for v in cells]
            ax.bar(x, means, width=width, color=colours[h], edgecolor="0.2", linewidth=0.6,
                   label=str(level))
            for xi, v in zip(x, cells, strict=True):
                lo, hi = _bar_ci(v)
                if np.isfinite(lo):
                    ax.plot([xi - cap, xi + cap, np.nan, xi, xi, np.nan, xi - cap, xi + cap],
                            [lo, lo, np.nan, lo, hi, np.nan, hi, hi], color="0.1",
                            linewidth=0.9, gid="errorbar")
        for h, level in enumerate(order):
            x = np.arange(len(groups)) - 0.4 + width * (h + 0.5)
            for xi, v in zip(x, [by_cell.get((g, level), np.empty(0)) for g in groups],
                             strict=True):
                if len(v):
                    dx = rng.uniform(-jitter, jitter, len(v)) if len(v) > 1 else 0.0
                    ax.scatter(xi + dx, v, s=9, color="0.1", alpha=0.75, linewidths=0,
                               zorder=1.5)
        _mark_flat_bars(ax, order, groups, width, by_cell)
        names = [str(g) for g in groups]
        turn = sum(len(n) + 2 for n in names) > 34       # wider than one column's axis
        ax.set_xticks(range(len(groups)), names, rotation=30 if turn else 0,
                      ha="right" if turn else "center", rotation_mode="anchor")
        ax.set_xlim(-0.5, len(groups) - 0.5)
        ax.set_xlabel("")
        ax.set_ylabel(_label(measure))
        _legend_below(fig, ax, made=made, title=trial_type.replace("_", " "))
    return fig, ax


def zidphi_distribution(trials: pd.DataFrame, *, by: str = "group",
                        threshold: float = VTE_THRESHOLD, ax: Axes | None = None,
                        fig: Figure | None = None) -> tuple[Figure, Axes]:
    """Distribution of zIdPhi over recorded trials per group, with the VTE threshold."""
    df = trials.dropna(subset=["zidphi"])
    if df.empty:
        raise MissingData(f"no zIdPhi: {HINT_RECORD}")
    with print_style():
        fig, ax = _new(ax, fig, SINGLE_WIDE)
        sns.histplot(data=df, x="zidphi", hue=by, palette=palette(trials[by]), element="step",
                     stat="density", common_norm=False, bins=15, ax=ax)
        ax.axvline(threshold, color="0.2", ls="--", lw=0.8)
        ax.text(threshold, 1.0, f" VTE > {threshold:g}", transform=ax.get_xaxis_transform(),
                va="top", fontsize=6.5)
        ax.set_xlabel("zIdPhi (IdPhi z-scored within rat)")
        if ax.get_legend() is not None:
            sns.move_legend(ax, **_OUTSIDE, frameon=False, fontsize=PRINT_STYLE["legend.fontsize"],
                            title_fontsize=PRINT_STYLE["legend.fontsize"])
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
        ax.text(x, y, name, ha="center", va="center", fontsize=7, weight="bold", color="0.1",
                zorder=PLACE_ZORDER, gid="place",
                path_effects=[patheffects.withStroke(linewidth=2.0, foreground="white")])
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
    groups = _first_seen(names)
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
                    label=rat_name(g, ds["subject_in_group"].values[s]))
            ax.plot(x[-1] + off, y[-1] + off, "o", ms=3, color=colours[g], zorder=4,
                    gid="path-end")
        ax.set_title(f"{_unit_of(ds)} {episode}", fontsize=7)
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
                fig: Figure | None = None, letters: bool | None = None
                ) -> tuple[Figure, Axes | Sequence[Axes]]:
    """One theta sweep at the choice point: its branches over the maze, and how far ahead.

    Left: the maze, the rat's path so far (grey), the rat, and the cells each sweep branch
    reached at depths 1 … D (the decoded theta sequence), one colour per first action, the
    branch of the action taken drawn thicker; a branch whose first action runs into a wall
    (it stays on the rat's cell at depth 1) is drawn thin and dashed under the others. Right:
    the distance of each branch's decoded position from the rat against depth — the
    representation running ahead of the rat. Legends outside the data area.

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset with recorded sweeps (``sweep_x``/``sweep_y``).
    subject, recorded, step : int, optional
        Which sweep (positions along the dims); default: the widest sweep at a choice cell.
    ax : Axes or pair of Axes, optional
        One Axes draws the maze panel only (with its own legend).
    letters : bool, optional
        Panel letters a, b (default: when this function makes the figure).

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
    # the branches' first actions: all eight, or N, E, S, W in a 4-move maze; `action` and the
    # branch indices b below are positions along `branch`
    acts = [int(a) for a in ds["branch"].values] if "branch" in ds.coords else list(range(8))
    action = acts.index(action) if action in acts else -1
    px = ds["traj_x"].values[subject, recorded, : step + 1]
    py = ds["traj_y"].values[subject, recorded, : step + 1]
    colours = {b: mpl.colors.to_rgb(BRANCH_COLOURS[a]) for b, a in enumerate(acts)}
    single = ax is not None and not isinstance(ax, (list, tuple, np.ndarray))
    # a branch whose first action runs into a wall stays on the rat's cell at depth 1: drawn
    # under the real branches (thin, dashed), so that it never hides the one that moves
    walled = [bool(np.isfinite(bx[b]).any() and bx[b][0] == rx and by_[b][0] == ry)
              for b in range(bx.shape[0])]

    def style(b: int) -> dict:
        if walled[b]:
            return dict(lw=0.8, ls=(0, (2, 1.5)), alpha=0.7, zorder=2.2)
        return dict(lw=2.2 if b == action else 1.1, ls="-", alpha=0.95,
                    zorder=3.5 if b == action else 3.0)

    # branches that decode the same cells are one line, named by all their first actions, so
    # that every legend entry is a visible line
    seen: dict[tuple, list[int]] = {}
    for b in range(bx.shape[0]):
        ok = np.isfinite(bx[b])
        if ok.any():
            seen.setdefault((tuple(bx[b][ok]), tuple(by_[b][ok])), []).append(b)
    lines = [(action if action in bs else bs[0], bs) for bs in seen.values()]

    def label(bs: list[int]) -> str:
        text = ", ".join(ACTIONS[acts[b]] + (" (taken)" if b == action else "") for b in bs)
        return text + (" (wall)" if all(walled[b] for b in bs) else "")

    with print_style():
        made = ax is None
        if ax is None:
            fig = fig or Figure(figsize=(DOUBLE[0] + 0.4, DOUBLE[1]), layout="constrained")
            ax = fig.subplots(1, 2, width_ratios=[1.3, 1])
        else:
            fig = fig or (ax if single else ax[0]).figure
            for a in ([ax] if single else ax):
                style_axes(a)
        maze_ax = ax if single else ax[0]
        _draw_maze(maze_ax, world, movers_of(ds))
        maze_ax.plot(px, py, color="0.55", lw=1.2, zorder=2, label="path so far")
        for b, bs in lines:
            ok = np.isfinite(bx[b])
            xs, ys = np.r_[rx, bx[b][ok]], np.r_[ry, by_[b][ok]]
            st = style(b)
            maze_ax.plot(xs, ys, color=colours[b], label=label(bs), **st)
            maze_ax.scatter(xs[1:], ys[1:], s=np.linspace(14, 4, ok.sum()), color=colours[b],
                            zorder=st["zorder"] + 0.1, lw=0, alpha=st["alpha"])
        maze_ax.plot(rx, ry, "o", ms=6, mfc="white", mec="0.1", zorder=6, label="rat")
        episode = int(ds["recorded"].values[recorded])
        unit = _unit_of(ds)
        name = rat_name(ds["group"].values[subject], ds["subject_in_group"].values[subject])
        maze_ax.set_title(f"{name}, {unit} {episode}, step {step}", fontsize=7)
        if single:
            _legend(maze_ax, title="sweep branch (first action)")
        else:
            # one legend for both panels: the branches (drawn in both) and panel a's path,
            # rat and obstacle tracks, so that every line of the figure is named
            extra = [(h, lab) for h, lab in zip(*maze_ax.get_legend_handles_labels(),
                                                strict=True)
                     if lab in ("path so far", "rat", "moving obstacle track")]
            ahead = ax[1]
            for b, bs in lines:
                ok = np.isfinite(bx[b])
                d = np.hypot(bx[b][ok] - rx, by_[b][ok] - ry)
                st = style(b)
                ahead.plot(np.arange(1, ok.sum() + 1), d, marker="o", ms=2.5, color=colours[b],
                           label=label(bs), **st)
            ahead.set_xlabel("sweep depth")
            ahead.set_ylabel("decoded position ahead of the rat (cells)")
            handles, labels = ahead.get_legend_handles_labels()
            _legend(ahead, handles=handles + [h for h, _ in extra],
                    labels=labels + [lab for _, lab in extra],
                    title="sweep branch (first action)")
            if letters is None and made or letters:
                panel_letters(ax)
    return fig, ax


def _unit_of(ds: xr.Dataset) -> str:
    """:func:`time_unit` of a dataset: ``"trial"`` when its trials choose between places."""
    if "n_choices" in ds:
        return "trial" if float(np.nanmax(ds["n_choices"].values)) >= 2 else "episode"
    try:
        places = world_of(ds).layout.places
    except MissingData:
        return "episode"
    goals = {str(g) for g in np.unique(ds["goal"].values)} if "goal" in ds else set()
    # as the trial table's n_choices: the phase's choices, else the maze's named places
    return "trial" if len(goals) >= 2 or len(places) >= 2 else "episode"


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


# ----------------------------------------------------------------------------------------------
# Detours: the blocks in the maze, the routes chosen after meeting them
# ----------------------------------------------------------------------------------------------

def maze_blocks(ds: xr.Dataset, *, ax: Axes | None = None, fig: Figure | None = None
                ) -> tuple[Figure, Axes]:
    """The maze with every phase's block drawn: cells a phase closes, labelled by the phase.

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset whose protocol has phases with a ``layout`` of their own.

    Returns
    -------
    (Figure, Axes)

    Raises
    ------
    MissingData
        Without the protocol's layout, or when no phase closes a cell.
    """
    from .routes import blocked_cells

    blocks = {name: cells for name, cells in blocked_cells(ds).items() if cells}
    if not blocks:
        raise MissingData("no phase closes a cell: add a [[phases]] table with a layout that "
                          "blocks a path (docs/protocols.md, 'A phase's own walls')")
    world = world_of(ds)
    # Okabe–Ito from vermillion on: not the blue, orange and green of the routes beside it
    colours = [mpl.colors.to_rgb(OKABE_ITO[3 + i % 5]) for i in range(len(blocks))]
    h, w = world.layout.free.shape
    with print_style():
        fig, ax = _new(ax, fig, (SINGLE[0] + 1.2, min(SINGLE[0] * h / w, 4.5) + 0.3))
        _draw_maze(ax, world, movers_of(ds))
        for (name, cells), colour in zip(blocks.items(), colours, strict=False):
            for i, (x, y) in enumerate(sorted(cells)):
                ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, facecolor=colour, alpha=0.8,
                                       hatch="xx", edgecolor="white", lw=0, zorder=1,
                                       label=f"block in {name}" if i == 0 else None))
        ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5))
    return fig, ax


def route_choices(trials: pd.DataFrame, *, phases: Sequence[str], by: str = "group",
                  measure: str = "route_after_block", ax: Axes | None = None,
                  fig: Figure | None = None) -> tuple[Figure, Axes]:
    """Share of rats choosing each route on the first trial of each phase, stacked by route.

    Parameters
    ----------
    trials : pandas.DataFrame
        From :func:`hcvstr.analysis.measures.trial_table` (recorded trials carry ``measure``).
    phases : sequence of str
        The test phases, one bar group each (their first trial).
    by : str, default="group"
        One bar per value within each phase.
    measure : str, default="route_after_block"
        The route column (``""``: no route chosen, drawn as "none").

    Returns
    -------
    (Figure, Axes)

    Raises
    ------
    MissingData
        When the trial table has no ``measure`` or no recorded first trial of a phase.
    """
    if measure not in trials:
        raise MissingData(f"the trial table has no column '{measure}': record the test trials "
                          f"and mark the paths; {HINT_RECORD}")
    rows = []
    for ph in phases:
        d = trials[trials["phase"] == ph].sort_values(["subject", "episode"])
        d = d.groupby("subject").head(1)
        if d.empty or d[measure].isna().all():
            raise MissingData(f"no recorded first trial of phase '{ph}'")
        for g, part in d.groupby(by, sort=False):
            counts = part[measure].fillna("").astype(str).replace("", "none").value_counts()
            rows += [dict(phase=ph, group=g, route=r, share=c / len(part), n=len(part))
                     for r, c in counts.items()]
    table = pd.DataFrame(rows)
    routes = sorted(r for r in table["route"].unique() if r != "none")
    routes += ["none"] if "none" in set(table["route"]) else []
    colours = palette(routes)
    colours["none"] = (0.8, 0.8, 0.8)
    bars = list(dict.fromkeys(zip(table["phase"], table["group"], strict=True)))
    with print_style():
        fig, ax = _new(ax, fig, SINGLE_WIDE)
        for i, (ph, g) in enumerate(bars):
            part = table[(table["phase"] == ph) & (table["group"] == g)].set_index("route")
            bottom = 0.0
            for r in routes:
                v = float(part["share"].get(r, 0.0))
                ax.bar(i, v, bottom=bottom, color=colours[r], width=0.75, label=r)
                bottom += v
        ax.set_xticks(range(len(bars)), [f"{g}\n{ph}" for ph, g in bars])
        ax.set_ylim(0, 1)
        ax.set_ylabel(f"share of rats, first trial ({measure.replace('_', ' ')})")
        handles, labels = ax.get_legend_handles_labels()
        keep = dict(zip(labels, handles, strict=True))
        ax.legend([keep[r] for r in routes if r in keep], [r for r in routes if r in keep],
                  title="route", loc="center left", bbox_to_anchor=(1.02, 0.5))
    return fig, ax
