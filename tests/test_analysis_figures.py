"""Every figure renders without a display and is not blank."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from _analysis_data import make_dataset  # noqa: E402
from hcvstr.analysis import figures as F  # noqa: E402
from hcvstr.analysis.data import MissingData  # noqa: E402
from hcvstr.analysis.measures import trial_table  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402


@pytest.fixture(scope="module")
def sr():
    ds = make_dataset("bett2012_spatial_reversal", n_subjects=3, seed=1)
    return ds, trial_table(ds)


@pytest.fixture(scope="module")
def dynamic():
    ds = make_dataset("huang2024_dynamic", n_subjects=2, seed=1)
    return ds, trial_table(ds)


def _not_blank(fig, tmp_path, name):
    png, pdf = F.save_figure(fig, tmp_path, name, dpi=60)
    assert pdf.stat().st_size > 1000
    img = mpimg.imread(png)
    assert img.ndim == 3 and img[..., :3].var() > 1e-3, name


CASES = {
    "learning_curves": lambda ds, t: F.learning_curves(t, window=3),
    "accuracy": lambda ds, t: F.learning_curves(t, measure="correct", window=5),
    "sweep_certainty": lambda ds, t: F.sweep_certainty(t),
    "vte_by_group": lambda ds, t: F.vte_by_group(t),
    "vte_around_switch": lambda ds, t: F.vte_by_group(t, trial_type="around_switch"),
    "zidphi": lambda ds, t: F.zidphi_distribution(t),
    "maze_paths": lambda ds, t: F.maze_paths(ds),
    "theta_sweep": lambda ds, t: F.theta_sweep(ds),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_every_figure_renders_and_is_not_blank(name, sr, tmp_path):
    before = plt.get_fignums()
    fig, ax = CASES[name](*sr)
    assert isinstance(fig, Figure) and ax is not None
    _not_blank(fig, tmp_path, name)
    assert plt.get_fignums() == before  # no pyplot figure (no display state) was made


def test_maze_with_moving_obstacles_and_sweep_in_an_open_maze(dynamic, tmp_path):
    ds, _ = dynamic
    fig, ax = F.maze_paths(ds)
    assert any(p.get_label() == "moving obstacle track" for p in ax.patches)
    _not_blank(fig, tmp_path, "dynamic_maze")
    fig, _ = F.theta_sweep(ds)
    _not_blank(fig, tmp_path, "dynamic_sweep")


def test_figures_draw_into_given_axes(sr, tmp_path):
    ds, t = sr
    fig = Figure(figsize=(8, 6))
    axes = fig.subplots(2, 3)
    assert F.learning_curves(t, ax=axes[0, 0]) == (fig, axes[0, 0])
    assert F.vte_by_group(t, ax=axes[0, 1])[1] is axes[0, 1]
    assert F.maze_paths(ds, ax=axes[0, 2])[1] is axes[0, 2]
    assert F.theta_sweep(ds, ax=axes[1, 0])[1] is axes[1, 0]  # one Axes: the maze panel only
    pair = [axes[1, 1], axes[1, 2]]
    assert F.sweep_certainty(t, ax=pair)[1] is pair
    assert all(a.has_data() for a in axes.ravel())
    _not_blank(fig, tmp_path, "grid")


def test_figures_without_their_data_say_what_to_add():
    ds = make_dataset("tmaze_reversal", n_subjects=1, seed=0, record=())
    t = trial_table(ds)
    for fn in (F.maze_paths, F.theta_sweep):
        with pytest.raises(MissingData, match=r"\[record\]"):
            fn(ds)
    with pytest.raises(MissingData, match=r"\[record\]"):
        F.zidphi_distribution(t)
    with pytest.raises(MissingData, match="vte-dyna-q"):
        F.sweep_certainty(t.assign(sweep_depth_mean=0.0, certainty_mean=np.nan))


def test_pdf_font_subset_is_made_once_and_keeps_every_glyph(tmp_path):
    """The once-per-process font subset maps each glyph a PDF asks for to the same outline."""
    from fontTools.ttLib import TTFont
    from matplotlib import font_manager
    from matplotlib.backends import _backend_pdf_ps as pdf_ps
    from matplotlib.font_manager import FontPath
    from matplotlib.ft2font import FT2Font

    if F._ORIGINAL_SUBSET is None:
        pytest.skip("this matplotlib's PDF backend has another private API: nothing patched")
    path = font_manager.findfont("DejaVu Sans")
    charmap = FT2Font(path).get_charmap()
    original = TTFont(path)
    order = original.getGlyphOrder()

    def same(text):
        glyphs = {charmap[ord(c)] for c in text}
        with F._font_subset(FontPath(path, 0), glyphs) as sub:
            new_order = sub.font.getGlyphOrder()
            for g in glyphs:
                a, b = order[g], new_order[sub.glyph_index_map[g]]
                assert original["hmtx"][a] == sub.font["hmtx"][b]
                ga, gb = original["glyf"][a], sub.font["glyf"][b]
                assert ga.getCoordinates(original["glyf"])[0] == gb.getCoordinates(
                    sub.font["glyf"])[0]
            return len(new_order)

    F._SUBSETS.clear()
    n_base = same("path length")
    assert same("VTE 0.25 × Δφ −1") == n_base           # inside the base set: no new subset
    assert same("ΩΣ∞") > n_base                          # outside: made again, glyphs added
    assert same("path length Ω") == same("ΩΣ∞")          # and kept
    # save_figure patches matplotlib only while it writes, and the PDF embeds TrueType
    fig = Figure(figsize=(2, 1))
    fig.text(0.1, 0.5, "sham × lesion: Δφ ∞")
    (pdf,) = F.save_figure(fig, tmp_path, "font", formats=("pdf",))
    assert pdf_ps.get_glyphs_subset is F._ORIGINAL_SUBSET
    data = pdf.read_bytes()
    assert b"/FontFile2" in data and b"/CIDFontType2" in data
