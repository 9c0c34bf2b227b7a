"""Tolman & Honzik (1930): latent learning in a maze with blind alleys, and detours around blocks.

Beyond the report's figures, the latent-learning run draws blind-alley entries per trial by
group (:func:`alley_curves`) and the detour run the maze with its two blocks and the routes the
rats chose after meeting them (:func:`detour_routes`).
"""

from __future__ import annotations

# basic
from collections.abc import Mapping
from pathlib import Path
from typing import Any

# framework
import pandas as pd

# hcvstr
from hcvstr.analysis import figures
from hcvstr.analysis.data import MissingData, open_result

from . import Paper

__all__ = ["PAPER", "TEST_PHASES", "alley_curves", "detour_routes"]

#: The detour protocol's test phases, in run order.
TEST_PHASES = ("block-A", "block-B")


def alley_curves(trials: pd.DataFrame, out: Path, findings: Mapping[str, Any]) -> str:
    """Blind-alley entries per trial, one curve per group (phases shaded: reward onset)."""
    from matplotlib.figure import Figure

    if "alley_entries" not in trials:
        raise MissingData("no alley_entries: mark the blind alleys 'C' in [maze] layout")
    with figures.print_style():
        fig = Figure(figsize=(5.6, 4.6), layout="constrained")
        axes = fig.subplots(2, 1, sharex=True, sharey=True)
    lesioned = trials["group"].astype(str).str.startswith("lesion")
    for ax, part, title in ((axes[0], trials[~lesioned], "sham"),
                            (axes[1], trials[lesioned], "hippocampus lesioned")):
        if part.empty:
            ax.set_visible(False)
            continue
        figures.learning_curves(part, measure="alley_entries", ax=ax, fig=fig)
        ax.set_title(title, loc="right", pad=12, fontsize=figures.PRINT_STYLE["axes.titlesize"])
        ax.set_ylabel("blind-alley entries")
    axes[0].set_xlabel("")
    figures.panel_letters(axes)
    figures.save_figure(fig, out / "figures", "alley_curves")
    return "figures/alley_curves.png"


def detour_routes(trials: pd.DataFrame, out: Path, findings: Mapping[str, Any]) -> str:
    """The maze with both blocks, and the route each group chose after meeting the block.

    The dataset is read from beside the report directory (``<paper>/<protocol>.nc``, where
    :func:`hcvstr.studies.runner.reproduce` writes it).
    """
    from matplotlib.figure import Figure

    nc = out.parent / f"{out.name}.nc"
    if not nc.is_file():
        raise MissingData(f"{nc}: the dataset is needed for the maze")
    ds = open_result(nc)
    with figures.print_style():
        fig = Figure(figsize=(figures.DOUBLE[0], 3.0), layout="constrained")
        axes = fig.subplots(1, 2, width_ratios=[1, 1.4])
    figures.maze_blocks(ds, ax=axes[0], fig=fig)
    figures.route_choices(trials, phases=TEST_PHASES, ax=axes[1], fig=fig)
    figures.panel_letters(axes)
    figures.save_figure(fig, out / "figures", "detour_routes")
    ds.close()
    return "figures/detour_routes.png"


#: The paper.
PAPER = Paper(
    "tolman1930", "Tolman & Honzik (1930), Univ. Calif. Publ. Psychol. 4:215-232, 257-275",
    ("tolman1930_latent_learning", "tolman1930_detour"),
    key_figures={
        "tolman1930_latent_learning": (("alley_curves", "Blind-alley entries per trial "
                                                        "(Tolman & Honzik's error curves)"),),
        "tolman1930_detour": (("detour_routes", "The maze, blocks A and B, and the route chosen "
                                                "after meeting the block (first test trial)"),),
    },
    extra_figures={"tolman1930_latent_learning": (("alley curves", alley_curves),),
                   "tolman1930_detour": (("detour routes", detour_routes),)},
)
