"""Figures a journal accepts: bounded bands, legends outside the data, chance lines, per-rat
switches, trial/episode axes, one way of naming rats, walled sweep branches underneath, place
letters on top, panel letters, and the print style on axes passed in — checked on the drawn
artists' coordinates."""

import re

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402
from _analysis_data import make_dataset  # noqa: E402
from hcvstr.analysis import figures as F  # noqa: E402
from hcvstr.analysis.measures import trial_table  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from hcvstr import ACTIONS  # noqa: E402


@pytest.fixture(scope="module")
def sr():
    ds = make_dataset("bett2012_spatial_reversal", n_subjects=3, seed=2)
    return ds, trial_table(ds)


@pytest.fixture(scope="module")
def tr():
    ds = make_dataset("tmaze_reversal", n_subjects=3, seed=2)
    return ds, trial_table(ds)


@pytest.fixture(scope="module")
def dyn():
    ds = make_dataset("huang2024_dynamic", n_subjects=2, seed=2)
    return ds, trial_table(ds)


def _bands(ax) -> list[np.ndarray]:
    return [p.get_paths()[0].vertices for p in ax.collections
            if isinstance(p, PolyCollection) and p.get_paths()]


def test_accuracy_bands_stay_in_zero_one(sr, tr):
    for _, t in (sr, tr):
        for window in (1, 5):
            _, ax = F.learning_curves(t, measure="correct", window=window)
            bands = _bands(ax)
            assert bands
            y = np.concatenate([b[:, 1] for b in bands])
            y = y[np.isfinite(y)]
            assert y.min() >= 0.0 and y.max() <= 1.0


def test_count_and_length_bands_stay_non_negative(sr, tr):
    for t in (sr[1], tr[1]):
        for measure in ("vte", "path_length", "sweep_depth_mean"):
            _, ax = F.learning_curves(t, measure=measure)
            y = np.concatenate([b[:, 1] for b in _bands(ax)])
            assert np.nanmin(y) >= 0.0, measure
    _, axes = F.sweep_certainty(tr[1])
    for a in axes:
        y = np.concatenate([b[:, 1] for b in _bands(a)])
        assert np.nanmin(y) >= 0.0


def test_vte_error_bars_stay_non_negative(sr):
    _, ax = F.vte_by_group(sr[1], measure="vte")
    ys = np.concatenate([ln.get_ydata() for ln in ax.lines if len(ln.get_ydata())])
    assert np.nanmin(ys) >= 0.0


def _outside(fig, ax, legend) -> bool:
    fig.draw_without_rendering()
    box, area = legend.get_window_extent(), ax.get_window_extent()
    return not box.overlaps(area)


def _legends(fig, ax=None) -> list:
    """Every legend of the figure: its axes' and the figure's own."""
    axes = fig.axes + [c for a in fig.axes for c in a.child_axes]
    return [a.get_legend() for a in axes if a.get_legend() is not None] + list(fig.legends)


def test_legends_sit_outside_the_data_area_and_fit_a_column(sr, tr):
    _, t = sr
    for fig, ax in (F.learning_curves(t), F.learning_curves(t, measure="correct", window=5),
                    F.vte_by_group(t), F.zidphi_distribution(t)):
        (legend,) = _legends(fig)
        assert _outside(fig, ax, legend)
        for rug in ax.child_axes:
            assert not legend.get_window_extent().overlaps(rug.get_window_extent())
        # under a one-column figure, or beside it within the wide single-plot size
        assert legend.get_window_extent().width <= fig.bbox.width
        assert fig.get_figwidth() <= F.SINGLE_WIDE[0]
    fig, ax = F.learning_curves(t)
    assert fig.get_figwidth() == F.SINGLE[0] and fig.legends      # one column, legend under
    fig.draw_without_rendering()
    assert fig.legends[0].get_window_extent().y1 < min(
        a.get_window_extent().y0 for a in [ax, *ax.child_axes])
    fig, axes = F.sweep_certainty(tr[1])
    (legend,) = _legends(fig)
    assert all(_outside(fig, a, legend) for a in axes)
    fig, axes = F.theta_sweep(tr[0])
    assert _outside(fig, axes[1], axes[1].get_legend())
    fig = Figure()
    ax = fig.subplots()
    F.theta_sweep(tr[0], ax=ax)
    assert _outside(fig, ax, ax.get_legend())
    fig = Figure(layout="constrained")       # axes passed in: the legend beside them
    ax = fig.subplots()
    F.learning_curves(t, ax=ax)
    assert ax.get_legend() is not None and not fig.legends


#: Lines that belong to a labelled line or bar (a path's end dot, a bar's CI): not in a legend.
_PARTS = {"errorbar", "path-end"}


def _line_colour(line):
    if line.get_linestyle() in ("None", "", " "):
        return (matplotlib.colors.to_hex(line.get_markerfacecolor()),
                matplotlib.colors.to_hex(line.get_markeredgecolor()))
    return matplotlib.colors.to_hex(line.get_color())


def _every_line_named_and_no_colour_twice(fig):
    legends = _legends(fig)
    named = {t.get_text() for lg in legends for t in lg.get_texts()}
    for a in fig.axes:
        for ln in a.lines:
            if ln.get_gid() in _PARTS or not len(ln.get_xdata()):
                continue
            label = ln.get_label().lstrip("_")
            assert label in named, f"a line not in any legend: {label!r}"
    for lg in legends:
        colours = [_line_colour(h) for h in lg.legend_handles if isinstance(h, Line2D)]
        assert len(colours) == len(set(colours)), f"a colour twice in one legend: {colours}"


def test_every_line_is_in_a_legend_and_no_legend_repeats_a_colour(sr, tr, dyn):
    many = sr[1].copy()
    names = ["a", "b", "c", "d", "e", "f", "g", "h"]          # 8 groups: the 8 colours
    many["group"] = [names[int(s) % 8] for s in many["subject"]]
    many = pd.concat([many.assign(subject=many["subject"] + 100 * k,
                                  group=[names[(int(s) + k) % 8] for s in many["subject"]])
                      for k in range(3)], ignore_index=True)
    for fig, _ in (F.learning_curves(sr[1]), F.learning_curves(sr[1], measure="correct"),
                   F.learning_curves(tr[1], measure="correct"), F.learning_curves(many),
                   F.sweep_certainty(tr[1]), F.sweep_certainty(many), F.vte_by_group(sr[1]),
                   F.maze_paths(dyn[0]), F.maze_paths(sr[0]), F.theta_sweep(dyn[0]),
                   F.theta_sweep(tr[0]), F.theta_sweep(sr[0])):
        _every_line_named_and_no_colour_twice(fig)
    # the dashed line of a switch all rats share is in the legend
    assert "goal switch" in {t.get_text() for lg in _legends(F.learning_curves(tr[1])[0])
                             for t in lg.get_texts()}


def test_palettes_are_okabe_ito_with_no_colour_twice():
    assert len(set(F.OKABE_ITO)) == 8 and set(F.BRANCH_COLOURS) == set(F.OKABE_ITO)
    eight = F.palette(list("abcdefgh"))
    assert [matplotlib.colors.to_hex(c) for c in eight.values()] == [c.lower()
                                                                    for c in F.OKABE_ITO]
    twelve = F.palette([f"g{i}" for i in range(12)])          # beyond 8: still distinct
    assert len({matplotlib.colors.to_hex(c) for c in twelve.values()}) == 12


def test_theta_sweep_gives_each_first_action_its_own_colour(dyn):
    fig, axes = F.theta_sweep(dyn[0])
    lines = [ln for ln in axes[1].lines if not ln.get_label().startswith("_")]
    assert len(lines) >= 3
    colours = [matplotlib.colors.to_hex(ln.get_color()) for ln in lines]
    assert len(set(colours)) == len(colours)
    first = {ln.get_label().split(",")[0].split(" ")[0]: c
             for ln, c in zip(lines, colours, strict=True)}
    for action, colour in first.items():
        assert colour == F.BRANCH_COLOURS[ACTIONS.index(action)].lower()


def test_bars_of_height_zero_or_without_rats_are_marked(sr):
    t = sr[1].copy()
    t.loc[(t["group"] == "lesion") & (t["trial_type"] == "post"), "vte"] = 0.0
    _, ax = F.vte_by_group(t)
    zero = [a for a in ax.texts if a.get_gid() == "zero-bar"]
    assert len(zero) == 1 and zero[0].get_text() == "0"
    # the mark sits on the lesion group's post bar
    assert zero[0].xy[0] == pytest.approx(1 + 0.2) and zero[0].xy[1] == 0.0
    t = t[~((t["group"] == "sham") & (t["trial_type"] == "pre"))]
    _, ax = F.vte_by_group(t)
    assert [a.get_text() for a in ax.texts if a.get_gid() == "empty-bar"] == ["n/a"]
    t.loc[(t["group"] == "sham") & (t["trial_type"] == "post"), "vte"] = 1e-3
    _, ax = F.vte_by_group(t)
    assert [a.get_text() for a in ax.texts if a.get_gid() == "small-bar"] == ["0.001"]


def _chance(ax):
    return [ln for ln in ax.lines if ln.get_gid() == "chance"]


def test_accuracy_plots_have_the_chance_line(sr, tr):
    _, ax = F.learning_curves(sr[1], measure="correct")
    (line,) = _chance(ax)
    assert np.allclose(line.get_ydata(), 1 / 3)   # three arms of the plus maze
    _, ax = F.learning_curves(tr[1], measure="correct")
    assert np.allclose(_chance(ax)[0].get_ydata(), 1 / 2)
    _, ax = F.learning_curves(tr[1], measure="correct", chance=0.25)
    assert np.allclose(_chance(ax)[0].get_ydata(), 0.25)
    assert not _chance(F.learning_curves(tr[1], measure="correct", chance=False)[1])
    assert not _chance(F.learning_curves(tr[1])[1])                # not on path length
    vd = trial_table(make_dataset("bett2012_visual_discrimination", n_subjects=2, seed=1))
    (line,) = _chance(F.learning_curves(vd, measure="correct")[1])
    assert set(np.round(line.get_ydata(), 6)) == {0.5, round(1 / 3, 6)}  # 2, then 3 choices


def test_serial_reversal_marks_each_rats_own_switches_in_an_axes_of_their_own(sr, tr):
    _, t = sr
    fig, ax = F.learning_curves(t, measure="correct", window=5)
    (rug,) = ax.child_axes
    assert rug.get_gid() == "switch-rug"
    ticks = [c for c in rug.collections if c.get_gid() == "switch-rug"]
    assert ticks and not [c for c in ax.collections if c.get_gid() == "switch-rug"]
    n_ticks = sum(len(c.get_segments()) for c in ticks)
    d = t.sort_values(["subject", "episode"])
    changed = (d["block"] != d.groupby("subject")["block"].shift()) & (d["block"] > 0)
    assert n_ticks == int(changed.sum())
    # one row per rat, and no tick inside the data axes: the rug lies under them
    rows = {int(np.floor(s[0][1])) for c in ticks for s in c.get_segments()}
    assert rows <= set(range(d["subject"].nunique()))
    assert len(rows) == d.loc[changed, "subject"].nunique()
    fig.draw_without_rendering()
    data, strip = ax.get_window_extent(), rug.get_window_extent()
    assert strip.y1 < data.y0 and not strip.overlaps(data)
    assert ax.get_ylim() == pytest.approx((-0.02, 1.02))      # the data's range, untouched
    # the x axis is the rug's: its tick labels and label under the rug
    assert rug.get_xlabel() == "trial" and ax.get_xlabel() == ""
    assert rug.get_xlim() == ax.get_xlim()
    assert F.switch_marks(t) == (False, True)
    # two panels: one rug, under the lower one
    _, axes = F.sweep_certainty(t)
    assert not axes[0].child_axes and len(axes[1].child_axes) == 1
    # a reversal where every rat switches together keeps one dashed line and no rug
    _, ax = F.learning_curves(tr[1])
    assert not ax.child_axes and F.switch_marks(tr[1]) == (True, False)
    assert [ln for ln in ax.lines if ln.get_gid() == "switch"]


def _xlabel(ax) -> str:
    """The x label of a curve's axes, or of the switch rug under it (which carries the x axis)."""
    return ax.get_xlabel() or "".join(c.get_xlabel() for c in ax.child_axes)


def test_x_axis_counts_trials_on_rat_tasks_and_episodes_in_robot_mazes(sr, tr, dyn):
    assert _xlabel(F.learning_curves(sr[1], measure="correct")[1]) == "trial"
    assert F.learning_curves(tr[1])[1].get_xlabel() == "trial"
    assert F.sweep_certainty(tr[1])[1][1].get_xlabel() == "trial"
    assert F.learning_curves(dyn[1])[1].get_xlabel() == "episode"
    assert F.maze_paths(dyn[0])[1].get_title().startswith("episode ")
    assert F.maze_paths(tr[0])[1].get_title().startswith("trial ")


def test_rats_are_named_group_and_index_everywhere(tr, sr):
    ds = sr[0]
    _, ax = F.maze_paths(ds)
    names = [t.get_text() for t in ax.get_legend().get_texts()]
    assert names and all(re.fullmatch(r"(sham|lesion) \d+", n) for n in names)
    _, axes = F.theta_sweep(ds)
    title = axes[0].get_title()
    assert re.match(r"(sham|lesion) \d+, trial \d+, step \d+", title)
    assert F.rat_name("sham", np.int64(3)) == "sham 3"


def _sweep_with_a_wall(ds):
    """A copy of ``ds`` whose chosen sweep has a first branch into a wall (stays put)."""
    ds = ds.copy(deep=True)
    s, r, k = F._pick_sweep(ds, F.world_of(ds))
    rx, ry = ds["traj_x"].values[s, r, k], ds["traj_y"].values[s, r, k]
    real = [b for b in range(8) if np.isfinite(ds["sweep_x"].values[s, r, k, b]).any()]
    free = [b for b in range(8) if b not in real]
    src = real[0]
    x = ds["sweep_x"].values[s, r, k, src].copy()
    y = ds["sweep_y"].values[s, r, k, src].copy()
    x[1:], y[1:] = x[:-1].copy(), y[:-1].copy()   # the wall costs one step: stay, then go
    x[0], y[0] = rx, ry
    ds["sweep_x"].values[s, r, k, free[0]] = x
    ds["sweep_y"].values[s, r, k, free[0]] = y
    return ds, (s, r, k)


def test_walled_branches_lie_under_the_real_ones_and_place_letters_on_top(tr):
    ds, (s, r, k) = _sweep_with_a_wall(tr[0])
    fig, axes = F.theta_sweep(ds, subject=s, recorded=r, step=k)
    for a in axes:
        lines = [ln for ln in a.lines if ln.get_label() and not ln.get_label().startswith("_")
                 and ln.get_label() not in ("path so far", "rat")]
        wall = [ln for ln in lines if ln.get_label().endswith("(wall)")]
        real = [ln for ln in lines if not ln.get_label().endswith("(wall)")]
        assert wall and real
        assert max(ln.get_zorder() for ln in wall) < min(ln.get_zorder() for ln in real)
        # every legend entry is a line of its own (branches with the same cells are merged)
        data = [tuple(np.r_[ln.get_xdata(), ln.get_ydata()]) for ln in lines]
        assert len(set(data)) == len(data)
    maze = axes[0]
    places = [t for t in maze.texts if t.get_gid() == "place"]
    assert {t.get_text() for t in places} >= {"A", "B", "S"}
    top = max(a.get_zorder() for a in [*maze.lines, *maze.collections, *maze.patches])
    assert min(t.get_zorder() for t in places) > top
    _, ax = F.maze_paths(tr[0])
    places = [t for t in ax.texts if t.get_gid() == "place"]
    assert places and min(t.get_zorder() for t in places) > max(ln.get_zorder()
                                                                 for ln in ax.lines)


def test_multi_panel_figures_have_panel_letters(tr):
    for _fig, axes in (F.sweep_certainty(tr[1]), F.theta_sweep(tr[0])):
        letters = [t.get_text() for a in axes for t in a.texts if t.get_gid() == "panel-letter"]
        assert letters == ["a", "b"]
    fig = Figure()
    pair = fig.subplots(2, 1)
    F.sweep_certainty(tr[1], ax=pair)        # the user's figure: no letters unless asked
    assert not [t for a in pair for t in a.texts if t.get_gid() == "panel-letter"]
    F.sweep_certainty(tr[1], ax=pair, letters=True)
    assert [t.get_text() for a in pair for t in a.texts if t.get_gid() == "panel-letter"]


def test_print_style_is_applied_to_axes_passed_in(sr, tr):
    fig = Figure()
    axes = fig.subplots(2, 3)   # made outside print_style: top/right spines, 10 pt ticks
    F.learning_curves(sr[1], ax=axes[0, 0])
    F.vte_by_group(sr[1], ax=axes[0, 1])
    F.maze_paths(sr[0], ax=axes[0, 2])
    F.sweep_certainty(tr[1], ax=[axes[1, 0], axes[1, 1]])
    F.zidphi_distribution(sr[1], ax=axes[1, 2])
    for a in (axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1], axes[1, 2]):
        assert not a.spines["top"].get_visible() and not a.spines["right"].get_visible()
        x_axis = a.child_axes[0].xaxis if a.child_axes else a.xaxis   # a rug carries the x axis
        assert x_axis.get_ticklabels()[0].get_fontsize() == F.PRINT_STYLE["xtick.labelsize"]
        assert a.yaxis.label.get_fontsize() == F.PRINT_STYLE["axes.labelsize"]


def test_bootstrap_band_is_bounded_and_reproducible():
    rng = np.random.default_rng(1)
    v = (rng.random((50, 4)) < 0.9).astype(float)      # four rats, mostly correct
    m, lo, hi = F.bootstrap_band(v, rng=np.random.default_rng(3))
    assert np.all((0 <= lo) & (lo <= m + 1e-12) & (m <= hi + 1e-12) & (hi <= 1))
    m2, lo2, hi2 = F.bootstrap_band(v, rng=np.random.default_rng(3))
    assert np.array_equal(lo, lo2) and np.array_equal(hi, hi2)
    one = F.bootstrap_band(v[:, :1])
    assert np.array_equal(one[1], one[0])                # one rat: no band
    assert isinstance(Line2D, type)
