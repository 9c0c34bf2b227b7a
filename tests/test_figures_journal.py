"""Figures a journal accepts: bounded bands, legends outside the data, chance lines, per-rat
switches, trial/episode axes, one way of naming rats, walled sweep branches underneath, place
letters on top, panel letters, and the print style on axes passed in — checked on the drawn
artists' coordinates."""

import re

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from _analysis_data import make_dataset  # noqa: E402
from hcvstr.analysis import figures as F  # noqa: E402
from hcvstr.analysis.measures import trial_table  # noqa: E402
from matplotlib.collections import LineCollection, PolyCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402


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


def test_legends_sit_outside_the_data_area(sr, tr):
    _, t = sr
    for fig, ax in (F.learning_curves(t), F.learning_curves(t, measure="correct", window=5),
                    F.vte_by_group(t), F.zidphi_distribution(t)):
        assert ax.get_legend() is not None and _outside(fig, ax, ax.get_legend())
    fig, axes = F.sweep_certainty(tr[1])
    assert _outside(fig, axes[0], axes[0].get_legend())
    fig, axes = F.theta_sweep(tr[0])
    assert _outside(fig, axes[1], axes[1].get_legend())
    fig = Figure()
    ax = fig.subplots()
    F.theta_sweep(tr[0], ax=ax)
    assert _outside(fig, ax, ax.get_legend())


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


def test_serial_reversal_marks_each_rats_own_switches(sr, tr):
    _, t = sr
    _, ax = F.learning_curves(t, measure="correct", window=5)
    rugs = [c for c in ax.collections if isinstance(c, LineCollection)
            and c.get_gid() == "switch-rug"]
    assert rugs
    n_ticks = sum(len(c.get_segments()) for c in rugs)
    d = t.sort_values(["subject", "episode"])
    changed = (d["block"] != d.groupby("subject")["block"].shift()) & (d["block"] > 0)
    assert n_ticks == int(changed.sum())
    # one row per rat, in the strip under the data
    rows = {round(float(s[0][1]), 6) for c in rugs for s in c.get_segments()}
    assert len(rows) == d.loc[changed, "subject"].nunique() and max(rows) < F.RUG
    # a reversal where every rat switches together keeps one dashed line and no rug
    _, ax = F.learning_curves(tr[1])
    assert not [c for c in ax.collections if c.get_gid() == "switch-rug"]


def test_x_axis_counts_trials_on_rat_tasks_and_episodes_in_robot_mazes(sr, tr, dyn):
    assert F.learning_curves(sr[1], measure="correct")[1].get_xlabel() == "trial"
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
        assert a.xaxis.get_ticklabels()[0].get_fontsize() == F.PRINT_STYLE["xtick.labelsize"]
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
